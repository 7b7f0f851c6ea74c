"""The typed scenario: one frozen value per run, its sections generated from the schema, derived runs
made by ``with_``, one identity rule, and one ``jaxquad tune`` run that validates its scenario once
and builds each distinct set-up once."""

import dataclasses

import jax.numpy as jnp
import pytest
from cli_helpers import SETS

from jaxquad.app import cli
from jaxquad.config import identity, schema, typed
from jaxquad.config import scenario as scenario_lib
from jaxquad.config import validate as validation
from jaxquad.config.files import merged


def test_every_section_and_kind_is_a_frozen_class_whose_fields_carry_the_schema_keys():
    """Each fixed section's class has exactly its schema keys (same Key objects), each kind of a
    kinded section its kind's; the value refuses assignment."""
    for path, keys in schema.SECTIONS.items():
        assert typed._class(path).schema() == keys, path
        assert all(a is b for a, b in zip(typed._class(path).schema().values(), keys.values(), strict=True))
    for path, kinds in schema.KINDED.items():
        for kind, keys in kinds.items():
            assert typed._class(path, kind).schema() == keys, (path, kind)
    loaded = scenario_lib.load()
    with pytest.raises(dataclasses.FrozenInstanceError):
        loaded.integration.dt = 0.5  # type: ignore[misc]


def test_every_value_reads_as_the_document_gives_it_and_the_document_round_trips():
    """A field holds the merged file's value (lists as tuples), a key the file omits its Key's
    default; ``validate(document())`` gives the same value back, for every library scenario."""
    for name in scenario_lib.builtin_names():
        doc = merged([name])
        loaded = scenario_lib.validate(doc)
        for path, keys in schema.SECTIONS.items():
            node = doc
            for part in [p for p in path.split(".") if p]:
                node = node.get(part, {})
            for key, spec in keys.items():
                expected = node.get(key, spec.default)
                expected = tuple(expected) if isinstance(expected, list) else expected
                assert loaded.section(path).value(key) == expected, (name, path, key)
        assert scenario_lib.validate(loaded.document()) == loaded, name
        assert scenario_lib.validate(merged([name])) == loaded


def test_a_derived_run_changes_only_the_keys_asked_and_checks_each_value():
    loaded = scenario_lib.load()
    derived = loaded.with_({"integration.duration": 10.0, "controller.attitude.lambda": 2.0})
    assert (derived.integration.duration, derived.controller.attitude.lambda_) == (10.0, 2.0)
    assert (
        derived.with_({"integration.duration": 100.0, "controller.attitude.lambda": loaded.controller.attitude.lambda_})
        == loaded
    )
    assert derived.vehicle is loaded.vehicle  # untouched sections are shared, not copied
    with pytest.raises(scenario_lib.ScenarioError, match=r"^integration.dt = -1: expected a finite number > 0$"):
        loaded.with_({"integration.dt": -1})
    with pytest.raises(scenario_lib.ScenarioError, match=r"^integration.step = 1: not a key of \[integration\]$"):
        loaded.with_({"integration.step": 1})
    # The relations between keys are checked by relations(), as validate checks them.
    with pytest.raises(scenario_lib.ScenarioError, match=r"^metrics.window = 10.0: expected a number > 0 and <= "):
        scenario_lib.relations(loaded.with_({"integration.duration": 5.0}))


def test_one_identity_rule_ignores_where_results_go_and_names_what_changed():
    loaded = scenario_lib.load()
    moved = loaded.with_({"output.dir": "elsewhere", "montecarlo.dir": "x", "tune.dir": "y", "output.figures": False})
    assert identity.settings(moved, dtype="float32") == identity.settings(loaded, dtype="float32")
    changed = identity.settings(loaded.with_({"integration.dt": 0.002}), dtype="float32")
    assert identity.fingerprint(changed) != identity.fingerprint(identity.settings(loaded, dtype="float32"))
    assert {k for k in changed if changed[k] != identity.settings(loaded, dtype="float32").get(k)} == {"integration.dt"}


def test_one_tune_run_validates_once_and_builds_each_distinct_setup_once(tmp_path, monkeypatch):
    """``jaxquad tune`` with its validation studies and figures: the file is validated once, and each
    set-up (training, flown validation, tuned flown, tuned smooth, the scenario's own run before and
    after) is built once."""
    validated, built = [], []
    validate, build = scenario_lib.validate, scenario_lib.build
    counted = lambda doc, *given: validated.append(doc) or validate(doc, *given)
    for module in (scenario_lib, validation):  # the face and the module that defines it
        monkeypatch.setattr(module, "validate", counted)
    monkeypatch.setattr(scenario_lib, "build", lambda s, dtype: built.append((s, jnp.dtype(dtype))) or build(s, dtype))
    tiny = [
        "tune.method=random",
        "tune.iterations=1",
        "tune.train.samples=2",
        "tune.validation.samples=2",
        "tune.train.duration=0.5",
    ]
    code = cli.main(
        ["tune", "--x64", *SETS, *(a for item in tiny for a in ("--set", item)), "--set", "tune.bounds.mu1=[1.0, 50.0]"]
        + ["--out", str(tmp_path / "tune")]
    )
    assert code == 0
    assert len(validated) == 1
    assert len(built) == 6
    assert len(set(built)) == len(built)  # no set-up built twice
