"""Each gain is declared once, on its law (``controllers/<law>_gains.py``): the schema's keys, the
tunable and dispersible gains, the ``[tune.bounds]`` keys, the gains file's keys and tables, the
builder and the alias table are what the declarations generate, and no other module spells a gain's
scenario key."""

import pathlib
import re
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad
from jaxquad.config import gain_keys, scenario, schema
from jaxquad.config import tune_plan as tune_config
from jaxquad.config.keys import Key
from jaxquad.config.montecarlo_sections import DISPERSED, MONTECARLO_KINDED
from jaxquad.config.sections import SCENARIO_SECTIONS
from jaxquad.config.tune_sections import TUNE_SECTIONS
from jaxquad.controllers import euler_fts, pid, qabc, qasmc, se3
from jaxquad.controllers import gains as gain_paths
from jaxquad.controllers.gain_spec import FileKey, Gain
from jaxquad.math.vector import Vector3

# The gains NamedTuple of each declared section.
NAMEDTUPLES = {
    "controller.position": qabc.PositionGains,
    "controller.attitude": qasmc.AttitudeGains,
    "controller.euler": euler_fts.EulerAttitudeGains,
    "controller.se3": se3.SE3Gains,
    "controller.pid": pid.PIDGains,
}
SECTIONS = sorted(gain_keys.DECLARED)
PACKAGE = pathlib.Path(jaxquad.__file__).parent

# Quoted words that are a gain's key but mean something else where they occur (file -> why).
OTHER_MEANINGS = {
    "alpha": {
        "config/tune_sections.py": "the CVaR level tune.objective.alpha",
        "app/tune_warnings.py": "the CVaR level",
        "studies/tuning/objective.py": "the CVaR level",
    },
    "phi": {"studies/tuning/loop.py": "the history's column of the annealed width"},
    "power": {"math/elementary.py": "the elementary function"},
    "c1": {"controllers/qasmc.py": "the rho_patch option 'c1'", "math/smooth.py": "the patch 'c1'"},
}


def _expected_key(entry) -> Key:
    """The scenario Key a declared entry states, written out here field by field."""
    return Key(
        entry.type, entry.default, entry.unit, entry.doc, low=entry.low, high=entry.high, open_low=entry.open_low
    )


def _file_entries(section):
    """The declared entries the scenario file gives: all but the ratio gains (given by their parts)."""
    return [e for e in gain_keys.DECLARED[section] if isinstance(e, FileKey) or e.ratio is None]


@pytest.mark.parametrize("section", SECTIONS)
def test_declaration_is_the_namedtuple(section):
    """The declared gains are the NamedTuple's fields, in its order, each of the declared type."""
    gains = gain_keys.DECLARED[section].gains()
    assert tuple(g.name for g in gains) == NAMEDTUPLES[section]._fields
    assert all(g.type in ("float", "vec3") for g in gains)
    assert all((g.default is None) == (g.ratio is not None) for g in gains)


@pytest.mark.parametrize("section", SECTIONS)
def test_schema_keys_are_generated(section):
    """The section's gain keys come first, in the declaration's order, with the declared Keys; the
    keys after them are options, none of them a declared key."""
    entries = _file_entries(section)
    keys = list(SCENARIO_SECTIONS[section])
    assert keys[: len(entries)] == [e.key for e in entries]
    assert all(SCENARIO_SECTIONS[section][e.key] == _expected_key(e) for e in entries)
    declared = {e.key for e in gain_keys.DECLARED[section]}
    assert not declared & set(keys[len(entries) :])


def test_tunable_dispersible_and_bounds_are_generated():
    expected = [(g.key, s) for s in gain_keys.DECLARED for g in gain_keys.DECLARED[s].gains() if g.tunable]
    assert list(schema.TUNABLE.items()) == expected
    assert list(TUNE_SECTIONS["tune.bounds"]) == [key for key, _ in expected]
    for key, section in expected:
        gain = gain_keys.declared(section, key)
        bound = TUNE_SECTIONS["tune.bounds"][key]
        assert (bound.type, bound.unit, bound.high) == ("vec2", gain.unit, gain.high)
        assert bound.low == max(0.0, gain.low or 0.0)
    for section in SECTIONS:
        dispersible = [g.key for g in gain_keys.DECLARED[section].gains() if g.dispersible]
        assert list(DISPERSED[section]) == dispersible
        assert all(DISPERSED[section][k] is SCENARIO_SECTIONS[section][k] for k in dispersible)
        assert all(f"montecarlo.{section}.{k}" in MONTECARLO_KINDED for k in dispersible)
        not_dispersible = {g.key for g in gain_keys.DECLARED[section].gains()} - set(dispersible)
        assert not any(f"montecarlo.{section}.{k}" in MONTECARLO_KINDED for k in not_dispersible)


@pytest.mark.parametrize("section", SECTIONS)
def test_file_keys_and_aliases_are_generated(section):
    expected = []
    for gain in gain_keys.DECLARED[section].gains():
        expected += [part.key for part in gain.ratio] if gain.ratio else [gain.key]
        if gain.key != gain.name:
            assert gain_paths.ALIASES[gain.key] == gain.name
        for alias in gain.aliases:
            assert gain_paths.ALIASES[alias] == gain.name
    assert gain_keys.file_keys(section) == tuple(expected)


@pytest.mark.parametrize("kind", sorted(gain_keys.LAW_SECTIONS))
def test_builder_and_tables_are_generated(kind):
    """Each law's built gains hold the declared keys' values (a ratio: the quotient of its parts); the
    gains tables of changed gains give each changed value at its declared key, and load back."""
    loaded = scenario.load(None, [f"controller.kind='{kind}'"])
    built = scenario.build(loaded, jnp.float64).gains
    changed = jax.tree.map(lambda leaf: leaf * 0.75, built)
    tables = tune_config.gains_tables(changed, loaded)
    assert sorted(tables) == sorted(gain_keys.LAW_SECTIONS[kind])
    for section in gain_keys.LAW_SECTIONS[kind]:
        given = loaded.section(section)
        assert tuple(tables[section]) == gain_keys.file_keys(section)
        for gain in gain_keys.DECLARED[section].gains():
            path = gain_paths.parse(built, gain.name)
            leaf, new = gain_paths.get(built, path), gain_paths.get(changed, path)
            if isinstance(leaf, Vector3):
                leaf, new = leaf.stack(), new.stack()
            if gain.ratio is None:
                np.testing.assert_array_equal(
                    leaf, np.broadcast_to(np.asarray(given.value(gain.key), np.float64), leaf.shape)
                )
                np.testing.assert_array_equal(np.asarray(tables[section][gain.key], np.float64), new)
            else:
                numerator, denominator = (part.key for part in gain.ratio)
                assert float(leaf) == given.value(numerator) / given.value(denominator)
                assert tables[section][denominator] == given.value(denominator)
                assert tables[section][numerator] == float(new) * given.value(denominator)
    reloaded = scenario.build(tune_config.with_gains(loaded, tables), jnp.float64).gains
    for (path, leaf), (_, want) in zip(gain_paths.leaves(reloaded), gain_paths.leaves(changed), strict=True):
        leaf, want = (x.stack() if isinstance(x, Vector3) else x for x in (leaf, want))
        np.testing.assert_allclose(leaf, want, rtol=1e-15, atol=0, err_msg=".".join(path))


def _quoted(word: str) -> dict:
    """``{file relative to jaxquad/: count}`` of ``"word"`` or ``'word'`` in the package's sources."""
    pattern = re.compile(rf"[\"']{re.escape(word)}[\"']")
    counts = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        n = len(pattern.findall(path.read_text(encoding="utf-8")))
        if n:
            counts[path.relative_to(PACKAGE).as_posix()] = n
    return counts


DECLARED_KEYS = sorted({(entry.key, section) for section in SECTIONS for entry in gain_keys.DECLARED[section]}, key=str)


@pytest.mark.parametrize("key, section", DECLARED_KEYS)
def test_each_gain_key_is_spelled_once(key, section):
    """``grep '"mu1"' jaxquad``: the key is spelled once, in its law's declaration; any other quoted
    occurrence is a word of another meaning, in a file listed in OTHER_MEANINGS."""
    counts = _quoted(key)
    module = next(
        path
        for path in counts
        if path.startswith("controllers/")
        and path.endswith("_gains.py")
        and re.search(rf"(Gain|FileKey)\(\s*[\"']{re.escape(key)}[\"']", (PACKAGE / path).read_text())
    )
    assert counts.pop(module) == 1
    assert set(counts) <= set(OTHER_MEANINGS.get(key, {})), counts


def test_declarations_import_without_jax():
    """The declarations and the generated gain keys load before JAX (the CLI's early refusals)."""
    code = "import sys, jaxquad.config.gain_keys; assert 'jax' not in sys.modules, 'jax imported'"
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_gains_are_declared_as_gains():
    assert all(isinstance(e, (Gain, FileKey)) for s in SECTIONS for e in gain_keys.DECLARED[s])
    names = [g.name for s in SECTIONS for g in gain_keys.DECLARED[s].gains()]
    assert len(names) == len(set(names))  # a field names one gain across laws (plotting.gain_key)
