"""``jaxquad compare``: settings checked before compiling, one row per law on the same samples."""

import itertools
import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad.config import compare_plan as compare
from jaxquad.config import laws, scenario
from jaxquad.config.keys import ScenarioError
from jaxquad.sim.metrics import Metrics
from jaxquad.studies import compare as compare_study
from jaxquad.studies import statistics

F64 = jnp.float64

SHORT = """
name = "short"
[integration]
duration = 1.0
dt = 0.005
[metrics]
window = 0.5
settle_time = 0.5
"""


@pytest.mark.parametrize(
    "given, error, message",
    [
        ({"samples": 0}, compare.CompareError, r"^compare.samples = 0: expected an integer >= 1$"),
        (
            {"controllers": ["lqr"]},
            compare.CompareError,
            r"^compare.controllers = \['lqr'\]: expected a non-empty list ",
        ),
        ({"controllers": []}, compare.CompareError, r"^compare.controllers = \[\]: expected a non-empty list "),
        ({"scenarios": "paper"}, compare.CompareError, r"^compare.scenarios = 'paper': expected a non-empty list "),
        (
            {"gains": {"se3": "g.toml"}, "controllers": ["pid"]},
            compare.CompareError,
            r"^compare.gains = \{se3 = 'g.toml'\}: expected a table",
        ),
        ({"sample": 3}, compare.CompareError, r"^compare.sample = 3: unknown key; accepted keys: controllers, "),
        (
            {"scenarios": ["no_such_scenario"]},
            scenario.ScenarioError,
            r"^compare.scenarios = 'no_such_scenario': no such file, nor a library scenario \(one of .*inverted.*loop",
        ),
    ],
)
def test_bad_settings_name_the_key(given, error, message):
    with pytest.raises(error, match=message):
        compare.settings(given)


def test_the_default_comparison_flies_every_law_on_each_default_scenario():
    """With no ``[compare]`` table the plan has one row per (scenario, law), for every registered law
    (``laws.LAWS``) and distinct library scenarios, each with the default gains; each row builds as that
    scenario (same loop, truth, reference and initial state as the scenario under its own law) flown
    by that law (the law's gains pytree)."""
    config = compare.settings()
    rows = compare.row_scenarios(config)
    assert sorted(config.controllers) == sorted(laws.LAWS)
    assert len(set(config.scenarios)) == len(config.scenarios)
    assert set(config.scenarios) <= set(scenario.builtin_names())
    assert [(r.scenario, r.controller) for r in rows] == list(itertools.product(config.scenarios, config.controllers))
    assert {r.gains for r in rows} == {"default"}
    own = {name: scenario.build(scenario.load([name]), F64) for name in config.scenarios}
    paper = {kind: scenario.build(scenario.load(overrides=[f"controller.kind='{kind}'"]), F64) for kind in laws.LAWS}
    for row in rows:
        assert row.run.controller.kind == row.controller
        setup, flown = scenario.build(row.run, F64), own[row.scenario]
        assert setup.config == flown.config
        for part in ("plant", "reference", "x0"):
            assert jax.tree.structure(getattr(setup, part)) == jax.tree.structure(getattr(flown, part))
            for a, b in zip(jax.tree.leaves(getattr(setup, part)), jax.tree.leaves(getattr(flown, part))):
                np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=f"{row[:3]}: {part}")
        assert jax.tree.structure(setup.gains) == jax.tree.structure(paper[row.controller].gains)


def test_library_scenarios_load_under_every_law():
    """... and where a scenario runs its loops apart (the Crazyflies, position 100 Hz, attitude 500 Hz),
    a law without loops apart (se3, pid) is refused in one line and loads at one rate."""
    refused = []
    for name in scenario.builtin_names():
        for kind in laws.LAWS:
            override = f"controller.kind='{kind}'"
            try:
                loaded = scenario.load([name], [override])
            except ScenarioError as err:
                assert str(err).startswith("integration.rates.position = 100.0: controller.kind = "), str(err)
                assert "has no position and attitude loops apart" in str(err) and "\n" not in str(err)
                refused.append((name, kind))
                loaded = scenario.load([name], [override, "integration.rates.position=500.0"])
            assert loaded.controller.kind == kind
    assert sorted(refused) == [(name, kind) for name in ("cf2x", "crazyflie") for kind in ("pid", "se3")]


@pytest.mark.slow
def test_compare_writes_one_row_per_law_on_the_same_samples(tmp_path):
    """Two laws on a short scenario: both studies hold the same drawn samples, the table has a
    row for each and the Fig. 7 figure is written."""
    path = tmp_path / "short.toml"
    path.write_text(SHORT)
    out = tmp_path / "out"
    config = tmp_path / "compare.toml"
    config.write_text(
        f'[compare]\ncontrollers = ["qabc_qasmc", "euler_fts"]\nscenarios = ["{path}"]\nsamples = 3\ndir = "{out}"\n'
    )
    run = subprocess.run(
        [sys.executable, "-m", "jaxquad.app.cli", "compare", "--config", str(config), "--x64"],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr
    rows = json.loads((out / "comparison.json").read_text())["rows"]
    assert [r["controller"] for r in rows] == ["qabc_qasmc", "euler_fts"]
    assert all(r["samples"] == 3 and r["diverged"] == 0 for r in rows)
    studies = [np.load(out / "studies" / "short" / kind / "samples.npz") for kind in ("qabc_qasmc", "euler_fts")]
    for name in ("truth.mass.amplitude", "initial.position"):
        np.testing.assert_array_equal(studies[0][name], studies[1][name])
    assert not np.array_equal(studies[0]["pos_rms"], studies[1]["pos_rms"])
    assert len((out / "comparison.md").read_text().strip().splitlines()) == 2 + len(rows)
    assert (out / "fig7_short.png").stat().st_size > 10_000 and (out / "errors_short.png").exists()


def _metrics(diverged, **given):
    """A batched Metrics of ``len(diverged)`` samples: zeros, with ``given`` columns."""
    n = len(diverged)
    fields = {name: np.zeros(n) for name in Metrics._fields}
    return Metrics(**{**fields, "diverged": np.asarray(diverged), **given})


def test_the_means_are_over_the_non_diverged_samples_and_vectors_count_by_their_norm():
    metrics = _metrics(
        [False, True, False],
        pos_rms=np.array([1.0, 100.0, 3.0]),
        torque_rms=np.array([[3.0, 4.0, 0.0], [9.0, 9.0, 9.0], [0.0, 0.0, 1.0]]),
    )
    assert statistics.nondiverged_means(metrics, ("pos_rms", "torque_rms")) == {
        "diverged": 1,
        "pos_rms": 2.0,
        "torque_rms": 3.0,
    }
    every = statistics.nondiverged_means(_metrics([True, True]), ("pos_rms",))
    assert every["diverged"] == 2 and np.isnan(every["pos_rms"])


def test_a_rows_numbers_are_its_studys_means_and_percentile():
    columns = _metrics(
        [False, False, True, False, False], pos_rms_window=np.array([1.0, 2.0, 50.0, 3.0, 4.0])
    )._asdict()
    row = compare_study.row_metrics(columns)
    assert row["samples"] == 5 and row["diverged"] == 1 and row["pos_rms_window"] == 2.5
    assert row["pos_rms_window_p95"] == np.percentile([1.0, 2.0, 3.0, 4.0], 95)
    assert set(compare_study.ROW_MEANS) < set(row)
