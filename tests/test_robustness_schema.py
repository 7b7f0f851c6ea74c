"""The scenario schema against careless and hostile input: seeds that would wrap, tuning bounds outside
a gain's range, gains files that change more than gains, overrides given as one string, files too
large, too deep or not files at all, runs too long to count, and values shown as the user wrote them.
Each is refused in one line naming the key, the value and what is accepted, before anything compiles
(a scenario file's limits before JAX is imported), and nothing is written."""

import datetime
import math
import os
import re
import time
import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from cli_helpers import SETS, SHORT, _float64_after_each_command  # noqa: F401 (an autouse fixture)
from test_robustness import BEFORE_COMPILING_SECONDS, _main
from test_robustness_fresh_process import _fresh

from jaxquad.app import io
from jaxquad.config import dispersion, gain_keys, scenario, schema, worst_case_plan
from jaxquad.config import tune_plan as tune_config
from jaxquad.config.keys import SEED_MAX
from jaxquad.config.shown import EXCERPT, shown
from jaxquad.plant import sensors, signals
from jaxquad.studies import montecarlo, worst_case
from jaxquad.studies.tuning import candidates

SEED_RANGE = f"expected an integer >= 0 and <= {SEED_MAX}"
SHORT_LINE = 400  # characters: a message shows an excerpt of a value, never all of it


def _refused(capsys, tmp_path, line: str, command: str, *args) -> None:
    """``jaxquad COMMAND ARGS --out OUT`` exits 2 with the one line ``LINE`` before compiling, and writes nothing."""
    code, lines, seconds = _main(capsys, command, *args, "--out", tmp_path / "out")
    assert (code, lines) == (2, [f"jaxquad {command}: error: {line}"])
    assert seconds < BEFORE_COMPILING_SECONDS and len(lines[0]) < SHORT_LINE
    assert not (tmp_path / "out").exists()


def _set(*overrides) -> list:
    return [item for override in overrides for item in ("--set", override)]


# Seeds -------------------------------------------------------------------------------------------


def _seed_keys() -> dict:
    """``{dotted seed key: (section, kind or None)}`` of every seed in the schema."""
    found = {f"{path}.seed": (path, None) for path, keys in schema.SECTIONS.items() if "seed" in keys}
    for path, kinds in schema.KINDED.items():
        found.update({f"{path}.seed": (path, kind) for kind, keys in kinds.items() if "seed" in keys})
    return found


# What each seed key draws, from a scenario: one array of random numbers.
def _series(tree, field: str):
    """``field`` of every Signal in ``tree`` (one Signal, or a Vector3 of them), concatenated."""
    found = jax.tree.leaves(tree, is_leaf=lambda node: isinstance(node, signals.Signal))
    return np.concatenate([np.ravel(getattr(signal, field)) for signal in found])


def _walk(part):  # the random walk's normal draws, scaled
    return lambda loaded: _series(getattr(scenario.build(loaded).plant.truth, part), "series_amplitude")


def _gust(part):  # the gust's uniform phases
    return lambda loaded: _series(getattr(scenario.build(loaded).plant.disturbance, part), "series_phase")


def _sensor_errors(loaded):
    noise = scenario.build(loaded).plant.sensors
    return np.ravel([sensors.draw(noise, k, jnp.float64).position.stack() for k in range(3)])


def _study_samples(loaded):
    setup, seed = scenario.build(loaded), loaded.montecarlo.seed
    dispersed = dispersion.dispersions(loaded, setup.gains)
    return np.ravel([montecarlo.sample_setup(setup, dispersed, seed, i).plant.truth.mass.amplitude for i in range(2)])


def _tuning_batch(section):
    def draw(loaded):
        setup = scenario.build(loaded)
        dispersed = dispersion.dispersions(loaded, setup.gains)
        return np.ravel(
            tune_config.draw_batch(dispersed, setup, loaded.section(section).seed, 4).plants.truth.mass.amplitude
        )

    return draw


def _extra_starts(loaded):
    settings = tune_config.optimizer_settings(loaded)
    return np.ravel(candidates.starting_points(jnp.zeros(3), settings)[1:])  # row 0: the scenario's


def _search_starts(loaded):  # the gradient search's starting knots
    plan = worst_case_plan.plan(loaded, jnp.float64)
    return np.ravel(worst_case.make(plan.problem, plan.settings, jnp.float64).start().inner[0])


SEED_DRAWS = {
    "truth.mass.seed": _walk("mass"),
    "truth.inertia.seed": _walk("inertia"),
    "disturbance.force.seed": _gust("force"),
    "disturbance.torque.seed": _gust("torque"),
    "sensors.seed": _sensor_errors,
    "montecarlo.seed": _study_samples,
    "tune.seed": _extra_starts,
    "tune.train.seed": _tuning_batch("tune.train"),
    "tune.validation.seed": _tuning_batch("tune.validation"),
    "worst_case.seed": _search_starts,
}
# What makes each seed draw: a random walk, a gust, sensor noise, a dispersed parameter, extra starts.
SEEDED = {
    "truth.mass": "{kind = 'random_walk', sigma = 0.1",
    "truth.inertia": "{kind = 'random_walk', sigma = 0.1",
    "disturbance.force": "{kind = 'gust', sigma = 1.0",
    "disturbance.torque": "{kind = 'gust', sigma = 0.1",
}
DRAWING = [
    "sensors.position_sigma=0.1",
    "tune.starts=3",
    "montecarlo.truth.mass.amplitude={kind = 'uniform', low = 0.0, high = 0.5}",
]


def _with_seed(key: str, seed: int) -> list:
    path, kind = _seed_keys()[key]
    return [*DRAWING, f"{key}={seed}" if kind is None else f"{path}={SEEDED[path]}, seed = {seed}}}"]


def test_every_seed_key_is_the_schema_s_one_seed_kind():
    keys = _seed_keys()
    assert set(keys) == set(SEED_DRAWS)  # a new seed key needs its draw here
    for key, (path, kind) in keys.items():
        given = schema.SECTIONS[path]["seed"] if kind is None else schema.KINDED[path][kind]["seed"]
        assert (given.type, given.low, given.open_low, given.high) == ("int", 0, False, SEED_MAX), key


@pytest.mark.parametrize("key", sorted(SEED_DRAWS))
def test_every_seed_key_refuses_seeds_past_32_bits_and_draws_distinct_streams_below(key):
    """At 0, 1, 2**32 and 2**32 + 1: the two below 2**32 draw different arrays, the two above are refused."""
    for seed in (2**32, 2**32 + 1, 2**63, 2**64):
        with pytest.raises(scenario.ScenarioError, match=rf"^{key} = {seed}: {SEED_RANGE}$"):
            scenario.load(overrides=_with_seed(key, seed))
    first, second, again = (
        SEED_DRAWS[key](scenario.load(overrides=[*SHORT, *_with_seed(key, seed)])) for seed in (0, 1, 0)
    )
    assert first.size >= 2 and np.all(np.isfinite(first))
    np.testing.assert_array_equal(first, again)  # a seed is one stream ...
    assert np.all(first != second), key  # ... and another seed another stream


@pytest.mark.parametrize(
    "override, key",
    [
        ("sensors.seed=4294967296", "sensors.seed"),
        ("disturbance.force={kind = 'gust', seed = 9223372036854775808}", "disturbance.force.seed"),
        ("truth.inertia={kind = 'random_walk', seed = 4294967297}", "truth.inertia.seed"),
    ],
)
def test_a_seed_past_32_bits_is_refused_by_the_command(tmp_path, capsys, override, key):
    seed = override.rstrip("}").split("=")[-1].strip()
    _refused(capsys, tmp_path, f"{key} = {seed}: {SEED_RANGE}", "simulate", *SETS, *_set(override))


# Tuning bounds -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "bound, accepted",
    [
        ("eps=[0.001, 50]", "2 finite numbers >= 0 and <= 1"),
        ("power=[0.1, 2.0]", "2 finite numbers >= 0 and <= 1"),
        ("threshold=[0.001, inf]", "2 finite numbers >= 0 and <= 1"),
        ("mu1=[-1.0, 50.0]", "2 finite numbers >= 0 (inf allowed)"),
    ],
)
def test_a_tuning_bound_outside_its_gain_s_range_is_refused(tmp_path, capsys, bound, accepted):
    name, value = bound.split("=")
    _refused(
        capsys,
        tmp_path,
        f"tune.bounds.{name} = {value}: expected {accepted}",
        "tune",
        *SETS,
        "--set",
        f"tune.bounds.{bound}",
    )


def _gain_overrides(name: str, value: float) -> list:
    """The scenario overrides that give the gain ``name`` the value ``value``, under its law."""
    section = schema.TUNABLE[name]
    kind = next(k for k, sections in gain_keys.LAW_SECTIONS.items() if section in sections)
    given = (
        [f"{section}.c1={value * 5.0!r}", f"{section}.c2=5.0"] if name == "power" else [f"{section}.{name}={value!r}"]
    )
    return [f"controller.kind='{kind}'", *given]


@pytest.mark.parametrize("name", sorted(schema.TUNABLE))
def test_the_widest_bound_of_a_gain_holds_only_gains_the_scenario_accepts(name):
    """Tuning keeps a gain strictly inside its bound: a gain just inside either end of the widest
    accepted bound loads (as a written gains.toml must), and a bound past the gain's range is refused."""
    bound = schema.SECTIONS["tune.bounds"][name]
    high = bound.high if bound.high is not None else math.inf
    scenario.load(overrides=[f"tune.bounds.{name}=[{bound.low!r}, {shown(high)}]"])
    for value in (bound.low + 1e-9, min(high, 1e6) * (1.0 - 1e-9)):
        scenario.load(overrides=_gain_overrides(name, value))
    beyond = f"[{bound.low!r}, {high * 1.5!r}]" if math.isfinite(high) else "[-1.0, 1.0]"
    with pytest.raises(scenario.ScenarioError, match=rf"^tune.bounds.{name} = {re.escape(beyond)}: expected 2 finite"):
        scenario.load(overrides=[f"tune.bounds.{name}={beyond}"])


def test_a_gains_file_written_at_the_ends_of_the_bounds_loads(tmp_path):
    """The gains pytree at a tuned gain's most (just under its bound's high) written as gains.toml
    (``laws.tables``, ``io.write_toml``) loads with --gains and gives those gains back."""
    doc = scenario.load(overrides=["controller.attitude.eps=0.999999", "controller.attitude.c1=4.99999"])
    gains = scenario.build(doc).gains
    io.write_toml(tmp_path / "gains.toml", tune_config.gains_tables(gains, doc))
    loaded = scenario.build(scenario.load(gains=tmp_path / "gains.toml")).gains
    for got, expected in zip(jax.tree.leaves(loaded), jax.tree.leaves(gains), strict=True):
        np.testing.assert_allclose(got, expected, rtol=1e-15)


# Gains files -------------------------------------------------------------------------------------

SECTIONS_TEXT = "[controller.attitude], [controller.euler], [controller.pid], [controller.position], [controller.se3]"


@pytest.mark.parametrize(
    "text, problem",
    [
        (
            "[vehicle]\nmass = 1.0\n",
            "vehicle = {{mass = 1.0}} (in --gains '{}'): not a gain; a gains file holds only the gains of "
            + SECTIONS_TEXT,
        ),
        (
            "[tune]\niterations = 1\n",
            "tune = {{iterations = 1}} (in --gains '{}'): not a gain; a gains file holds only the gains of "
            + SECTIONS_TEXT,
        ),
        (
            "name = 'x'\n",
            "name = 'x' (in --gains '{}'): not a gain; a gains file holds only the gains of " + SECTIONS_TEXT,
        ),
        (
            "[controller]\nkind = 'pid'\n",
            "controller.kind = 'pid' (in --gains '{}'): not a gain; a gains file holds only the gains of "
            + SECTIONS_TEXT,
        ),
        (
            "[controller.attitude]\nmu1 = 12.0\nswitching = 'sign'\n",
            "controller.attitude.switching = 'sign' (in --gains '{}'): not a gain; the gains of "
            "[controller.attitude] are gamma1, mu1, lambda, Lambda_hat0, eps, phi, c1, c2",
        ),
        (
            "[controller.pid]\nkp = 2.0\n",
            "controller.pid.kp = 2.0 (in --gains '{}'): controller.kind = 'qabc_qasmc' has no such gain; its gains "
            "are in controller.position, controller.attitude",
        ),
        ("# nothing\n", "--gains = '{}': holds no gains; expected the gains of " + SECTIONS_TEXT),
    ],
)
def test_a_gains_file_holds_gains_of_the_flown_law_only(tmp_path, capsys, text, problem):
    path = tmp_path / "gains.toml"
    path.write_text(text)
    _refused(capsys, tmp_path, problem.format(path), "simulate", *SETS, "--gains", path)


def test_a_gains_file_of_gains_is_applied(tmp_path):
    (tmp_path / "gains.toml").write_text("[controller.attitude]\nmu1 = 12.0\nc1 = 2.0\n")
    doc = scenario.load(gains=tmp_path / "gains.toml")
    assert doc == scenario.load(overrides=["controller.attitude.mu1=12.0", "controller.attitude.c1=2.0"])


# Overrides given as one string ---------------------------------------------------------------------


def test_overrides_given_as_one_string_are_one_override_and_other_types_are_refused():
    assert scenario.load(overrides="vehicle.mass=2") == scenario.load(overrides=["vehicle.mass=2"])
    assert scenario.load(overrides="vehicle.mass=2").vehicle.mass == 2
    with pytest.raises(
        scenario.ScenarioError, match=r"^overrides = 3: expected a list of 'section.key=value' strings$"
    ):
        scenario.load(overrides=3)
    with pytest.raises(scenario.ScenarioError, match=r"^--set 2.0: expected a string section.key=value$"):
        scenario.load(overrides=["vehicle.mass=2", 2.0])
    with pytest.raises(
        scenario.ScenarioError,
        match=r"^--set \"vehicle.mass=1\\nvehicle.gravity=3\": expected one TOML value after '='$",
    ):
        scenario.load(overrides=["vehicle.mass=1\nvehicle.gravity=3"])


# Inputs too large, too deep, or no file ------------------------------------------------------------


def _limit_cases(tmp_path) -> list:
    """``(--config path, the line that refuses it)`` of files beyond a scenario's limits."""
    deep = tmp_path / "deep_tables.toml"
    deep.write_text("[" + ".".join(["a"] * 2000) + "]\nx = 1\n")
    arrays = tmp_path / "deep_arrays.toml"
    arrays.write_text("x = " + "[" * 2000 + "]" * 2000 + "\n")
    huge_name = tmp_path / "huge_name.toml"
    huge_name.write_text("name = '" + "x" * (50 * 2**20) + "'\n")
    huge_array = tmp_path / "huge_array.toml"
    huge_array.write_text("[vehicle]\ninertia = [" + "1.0, " * 10_000_000 + "]\n")
    long_array = tmp_path / "long_array.toml"
    long_array.write_text("[vehicle]\ninertia = [" + "1.0, " * 20_000 + "]\n")
    long_name = tmp_path / "long_name.toml"
    long_name.write_text("name = '" + "n" * 101 + "'\n")
    os.mkfifo(tmp_path / "fifo")
    too_large = "larger than the 1048576 bytes (1 MiB) a scenario file may hold; expected a TOML file"
    nested = "tables or arrays nested more than 10 deep; a scenario nests at most 10"
    return [
        ("/dev/zero", "--config = '/dev/zero': not a regular file (a character device); expected a TOML file"),
        (tmp_path / "fifo", f"--config = '{tmp_path}/fifo': not a regular file (a pipe); expected a TOML file"),
        (deep, "a." * 10 + f"a (in --config '{deep}'): {nested}"),
        (arrays, f"--config = '{arrays}': {nested}"),
        (huge_name, f"--config = '{huge_name}': {too_large}"),
        (huge_array, f"--config = '{huge_array}': {too_large}"),
        (
            long_array,
            f"vehicle.inertia = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, … (20000 items)] "
            f"(in --config '{long_array}'): expected an array of at most 10000 items",
        ),
        (
            long_name,
            f"name = '{'n' * EXCERPT}'… (101 characters): expected a string of at most 100 characters, "
            "without control characters",
        ),
    ]


@pytest.fixture(scope="module")
def beyond_limits(tmp_path_factory):
    return _limit_cases(tmp_path_factory.mktemp("limits"))


@pytest.mark.parametrize(
    "command, cases", [("simulate", slice(None)), ("montecarlo", slice(0, 3)), ("tune", slice(3, 6))]
)
def test_a_scenario_beyond_the_limits_is_refused_before_jax_is_imported(tmp_path, beyond_limits, command, cases):
    extra = ["--set", "tune.bounds.mu1=[1.0, 50.0]"] if command == "tune" else []
    for path, line in beyond_limits[cases]:
        code, lines, jax_imported, _ = _fresh(command, "--config", path, *extra, "--out", tmp_path / "out")
        assert (code, lines, jax_imported) == (2, [f"jaxquad {command}: error: {line}"], False), path
    assert not (tmp_path / "out").exists()


def test_overrides_beyond_the_limits_are_refused_at_once():
    """The library's overrides, which no command line bounds: a 10-million-element array and a 50 MB name."""
    for override in ("vehicle.inertia=[" + "1.0, " * 10_000_000 + "]", "name='" + "x" * (50 * 2**20) + "'"):
        with pytest.raises(scenario.ScenarioError) as info:
            scenario.load(overrides=[override])
        assert str(info.value).endswith(": longer than the 1048576 characters a scenario file may hold")
        assert len(str(info.value)) < SHORT_LINE
    with pytest.raises(
        scenario.ScenarioError,
        match=r"^'k{60}'… \(65 characters\) \(in --set\): a key of 65 characters; expected at most 64$",
    ):
        scenario.load(overrides=["k" * 65 + "=1"])


# Runs too long to count --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "command, overrides, line",
    [
        (
            "simulate",
            ["integration.duration=1e9", "metrics.window=1"],
            "integration.duration = 1000000000.0: gives 1e+12 steps of integration.dt = 0.001; expected at most "
            "2147483647 (2**31 - 1) steps",
        ),
        (
            "montecarlo",
            ["integration.duration=2147484", "metrics.window=1"],
            "integration.duration = 2147484: gives 2.15e+09 steps of integration.dt = 0.001; expected at most "
            "2147483647 (2**31 - 1) steps",
        ),
        (
            "tune",
            ["tune.bounds.mu1=[1.0, 50.0]", "tune.train.duration=1e9"],
            "[tune.train] gives a run that is not accepted: integration.duration = 1000000000.0: gives 1e+12 steps "
            "of integration.dt = 0.001; expected at most 2147483647 (2**31 - 1) steps",
        ),
    ],
)
def test_a_run_of_more_steps_than_int32_counts_is_refused_before_compiling(tmp_path, capsys, command, overrides, line):
    _refused(capsys, tmp_path, line, command, *_set(*overrides))


# Values shown as the user wrote them ---------------------------------------------------------------


@pytest.mark.parametrize(
    "override, line",
    [
        (
            "vehicle.mass=1e400",
            "vehicle.mass = 1e400 (in --set): overflows a 64-bit float (the largest is 1.798e+308); expected a "
            "number it holds",
        ),
        (
            "vehicle.max_thrust=-1_0e400",
            "vehicle.max_thrust = -1_0e400 (in --set): overflows a 64-bit float (the largest is 1.798e+308); "
            "expected a number it holds",
        ),
        (
            "controller.attitude.mu1=1e-400",
            "controller.attitude.mu1 = 1e-400 (in --set): underflows to 0 in a 64-bit float (the smallest is "
            "5e-324); expected a number it holds",
        ),
        ("vehicle.mass=true", "vehicle.mass = true: expected a finite number > 0"),
        ("vehicle.mass=1979-05-27T07:32:00Z", "vehicle.mass = 1979-05-27T07:32:00Z: expected a finite number > 0"),
        ("vehicle.mass=07:32:00", "vehicle.mass = 07:32:00: expected a finite number > 0"),
        (
            "vehicle.inertia=[1.0, false, 2.0]",
            "vehicle.inertia = [1.0, false, 2.0]: expected a finite number or 3 of them > 0",
        ),
        (
            'reference.kind="it\'s"',
            "reference.kind = \"it's\": expected one of 'paper', 'setpoint', 'circle', 'helix', 'figure8', 'lissajous'",
        ),
        ("controller.attitude.mu1={a = 1}", "controller.attitude.mu1 = {a = 1}: expected a finite number > 0"),
    ],
)
def test_a_value_is_shown_in_toml_as_written(tmp_path, capsys, override, line):
    _refused(capsys, tmp_path, line, "simulate", *SETS, "--set", override)


def test_a_float_that_overflows_in_a_file_is_named_with_the_file(tmp_path, capsys):
    path = tmp_path / "big.toml"
    path.write_text("[vehicle]\nmass = 1e400\n")
    _refused(
        capsys,
        tmp_path,
        f"vehicle.mass = 1e400 (in --config '{path}'): overflows a 64-bit float (the largest is 1.798e+308); "
        "expected a number it holds",
        "simulate",
        "--config",
        path,
    )


@pytest.mark.parametrize(
    "value",
    [
        True,
        0,
        -(2**63),
        2.5,
        -1e-300,
        1e39,
        math.inf,
        -math.inf,
        "paper",
        "it's",
        'a "b"\n\tc\\ \x00 \x7f é',
        "line\u2028separator\x85",
        datetime.datetime(1979, 5, 27, 7, 32, tzinfo=datetime.UTC),
        datetime.datetime(1979, 5, 27, 7, 32, 0, 999999),
        datetime.date(1979, 5, 27),
        datetime.time(7, 32, 1),
        [1, [2.0, "x"], []],
        {"kind": "uniform", "low": [0.1, 0.2], "a b": {"c": False}},
    ],
)
def test_shown_is_the_toml_of_the_value(value):
    assert tomllib.loads(f"v = {shown(value)}")["v"] == value


def test_a_string_with_a_line_break_is_refused_in_one_line():
    """Every character that ends a line for ``str.splitlines`` is escaped in the message and refused in a string key."""
    for text in ("a\nb", "a\rb", "a\x1eb", "a\x85b", "a\u2028b", "a\u2029b"):
        with pytest.raises(scenario.ScenarioError) as info:
            scenario.validate({**scenario.load().document(), "name": text})
        message = str(info.value)
        assert message.splitlines() == [message] and message.startswith(f"name = {shown(text)}: expected a string")
        assert tomllib.loads(f"v = {shown(text)}")["v"] == text


def test_shown_is_an_excerpt_of_a_large_value():
    assert shown(list(range(10_000_000))).endswith(", … (10000000 items)]")
    assert shown("x" * 50_000_000) == f"'{'x' * EXCERPT}'… (50000000 characters)"
    assert shown(10**5000) == "an integer of about 5000 digits"
    assert all(len(shown(v)) < 2 * EXCERPT for v in ([[0.5] * 1000] * 1000, {str(i): i for i in range(10**5)}))


def test_a_string_key_refuses_control_characters(tmp_path, capsys):
    line = 'output.dir = "a\\u0000b": expected a string of at most 4096 characters, without control characters'
    _refused(capsys, tmp_path, line, "simulate", *SETS, "--set", 'output.dir="a\\u0000b"')


def test_an_integer_of_more_digits_than_python_reads_is_not_valid_toml(tmp_path, capsys):
    path = tmp_path / "digits.toml"
    path.write_text("[montecarlo]\nseed = 1" + "0" * 5000 + "\n")
    code, lines, _ = _main(capsys, "montecarlo", "--config", path, "--out", tmp_path / "out")
    assert code == 2 and len(lines) == 1 and len(lines[0]) < SHORT_LINE
    assert lines[0].startswith(f"jaxquad montecarlo: error: --config = '{path}': not valid TOML (Exceeds the limit")


# Comparisons whose rows would collide ----------------------------------------------------------------


@pytest.mark.parametrize(
    "args, line",
    [
        (
            ["--controllers", "pid", "pid"],
            "--controllers = ['pid', 'pid']: expected a non-empty list of distinct 'qabc_qasmc', 'euler_fts', 'se3', "
            "'pid'",
        ),
        (
            ["--scenarios", "paper", "{}/paper.toml"],
            "--scenarios: 'paper' and '{}/paper.toml' would share the rows, figures and studies named 'paper'; "
            "expected scenarios of distinct names",
        ),
    ],
)
def test_a_comparison_refuses_rows_that_would_share_their_names(tmp_path, capsys, args, line):
    (tmp_path / "paper.toml").write_text("name = 'mine'\n")
    args = [a.format(tmp_path) for a in args]
    _refused(capsys, tmp_path, line.format(tmp_path), "compare", "--samples", "2", *args)


# Output keys that another key would make ineffective ----------------------------------------------


@pytest.mark.parametrize(
    "trajectory, figures, logged", [(True, True, True), (False, True, True), (True, False, True), (False, False, False)]
)
def test_the_figures_are_drawn_without_a_trajectory_file(trajectory, figures, logged):
    """``output.figures = true`` with ``output.trajectory = false`` logs the run for the figures (it
    was silently not drawn); only both false leave the run unlogged."""
    overrides = [f"output.trajectory={str(trajectory).lower()}", f"output.figures={str(figures).lower()}"]
    config = scenario.build(scenario.load(overrides=overrides)).config
    assert config.log_every == (scenario.load().output.log_every if logged else 0)


def test_a_key_is_shown_as_toml_writes_it(tmp_path, capsys):
    """A key with a line break or a space is quoted in the message (``vehicle."ma\\rss"``), as in TOML."""
    path = tmp_path / "keys.toml"
    path.write_text('[vehicle]\n"ma\\rss" = 1\n')
    _refused(
        capsys,
        tmp_path,
        'vehicle."ma\\rss" = 1: unknown key; accepted keys here: gravity, inertia, mass, max_thrust, max_torque, '
        "rotors",
        "simulate",
        "--config",
        path,
    )
    path.write_text('[controller.attitude]\n"mu 1" = 1.0\n')
    _refused(
        capsys,
        tmp_path,
        f"controller.attitude.'mu 1' = 1.0 (in --gains '{path}'): not a gain; the gains of [controller.attitude] are "
        "gamma1, mu1, lambda, Lambda_hat0, eps, phi, c1, c2",
        "simulate",
        *SETS,
        "--gains",
        path,
    )


def test_a_library_dict_of_a_huge_array_is_refused_at_once():
    """``scenario.validate`` of a dict no file limited: a 10-million-element vector or list key is refused
    in well under a second, with a short message (it took 48 s and printed 50 MB)."""
    huge = [1.0] * 10_000_000
    given = {
        "vehicle.inertia": {**scenario.load().document(), "vehicle": {"inertia": huge}},
        "montecarlo.controller.attitude.mu1.values": scenario.apply_overrides(
            scenario.load().document(), ["montecarlo.controller.attitude.mu1={kind = 'choice', values = [1.0]}"]
        ),
    }
    given["montecarlo.controller.attitude.mu1.values"]["montecarlo"]["controller"]["attitude"]["mu1"]["values"] = huge
    for key, doc in given.items():
        tic = time.perf_counter()
        with pytest.raises(scenario.ScenarioError) as info:
            scenario.validate(doc)
        assert time.perf_counter() - tic < 1.0
        assert str(info.value).startswith(f"{key} = [1.0, 1.0, ") and len(str(info.value)) < SHORT_LINE
        assert "(10000000 items)]: expected " in str(info.value)


def test_a_random_walk_shorter_than_the_run_is_refused(tmp_path, capsys):
    """The walk's expansion holds on [0, horizon] only: at twice the horizon every term's sine vanishes and
    the walk is back at exactly 0, so a run past the horizon would fly a walk that silently stops."""
    walk = signals.random_walk(jax.random.key(3), 1.0, 10.0)
    assert abs(float(signals.value(walk, jnp.asarray(10.0)))) > 0.1
    assert abs(float(signals.value(walk, jnp.asarray(20.0)))) < 1e-12
    line = "truth.inertia.horizon = 0.25: the walk holds on [0, horizon] only; expected >= integration.duration = 0.5"
    sets = _set("truth.inertia={kind = 'random_walk', sigma = 0.1, horizon = 0.25}")
    _refused(capsys, tmp_path, line, "simulate", *SETS, *sets)
    scenario.load(overrides=[*SHORT, "truth.inertia={kind = 'random_walk', sigma = 0.1, horizon = 0.5}"])
