"""Minimax tuning: a silent signal is zero and stacks, the training batch with its worst-case slots
flies each sample as it flies alone, the rounds resumed from a checkpoint equal the rounds run
straight, and bad settings are refused in one line before anything is traced."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from cli_helpers import SETS, _float64_after_each_command  # noqa: F401 (an autouse fixture)
from test_cli_worst_case import COMPILE_EVENTS, _main

from jaxquad.config import scenario as scenario_lib
from jaxquad.config import tune_plan
from jaxquad.plant import signals
from jaxquad.sim.rollout import rollout
from jaxquad.studies import minimax
from jaxquad.studies import worst_case as wc

STUDY = Path(__file__).resolve().parents[1] / "tuning" / "paper" / "tune.toml"

# 4 training samples and 4 validation samples of 1 s at 10 ms, 2 rounds of 1 gain iteration of a
# random search of 4 candidates, each after a search of 2 Monte Carlo batches of 2 over 4 knots.
TINY = {
    "tune.train.samples": 4,
    "tune.train.duration": 1.0,
    "tune.validation.samples": 4,
    "tune.validation.duration": 1.0,
    "tune.method": "random",
    "tune.population": 4,
    "tune.iterations": 2,
    "tune.adversary.rounds": 2,
    "tune.adversary.slots": 3,
    "worst_case.horizon": 1.0,
    "worst_case.knots": 4,
    "worst_case.budget": 0.0,
    "worst_case.iterations": 2,
    "worst_case.method": "mc_uniform",
    "worst_case.batch": 2,
    "metrics.window": 0.5,
    "metrics.settle_time": 0.5,
}


@pytest.fixture(scope="module")
def plan():
    doc = scenario_lib.load([STUDY], [])
    return tune_plan.plan(doc.with_(TINY), jnp.float64)


@pytest.mark.parametrize(
    "signal",
    [
        signals.sinusoid(0.3, 2.0, 0.4, offset=0.1),
        signals.step(0.5, 0.2, 0.1),
        signals.random_walk(jax.random.key(0), 0.2, 5.0),
        signals.filtered_noise(jax.random.key(1), 0.2, 1.0),
        signals.knots(jnp.asarray([0.1, -0.3, 0.2]), 0.0, 2.0),
    ],
)
def test_a_silent_signal_is_zero_everywhere_and_keeps_its_shapes(signal):
    quiet = signals.silent(signal)
    times = jnp.linspace(-1.0, 6.0, 301)
    assert np.all(np.asarray(jax.vmap(lambda t: signals.value(quiet, t))(times)) == 0.0)
    assert jax.tree.map(jnp.shape, quiet) == jax.tree.map(jnp.shape, signal)
    assert np.any(np.asarray(jax.vmap(lambda t: signals.value(signal, t))(times)) != 0.0)


def _flown(plan, plant, x0):
    """The training law's metrics of one sample (no sample axis)."""
    problem = plan.problem
    return rollout(problem.controller, problem.config, problem.gains, plant, problem.reference, x0).metrics


def test_the_slots_fly_the_worst_cases_and_the_training_samples_fly_as_without_them(plan):
    """The paper's training samples have no disturbance and no knots, the worst cases both: the batch
    pads each side with terms of size 0, which add exactly 0. So the training samples' metrics are
    those of their batch without the slots, bit for bit, and each slot's are its worst case's flown
    alone (to round-off: a batched run and a single one compile to other vector code)."""
    search, train = plan.search.problem, plan.problem.train
    assert train.plants.disturbance is None and train.plants.truth.mass.knot_values.shape == (4, 0)
    knots = [np.asarray(wc.values(search.box, z)) for z in wc.uniform(search.box, jax.random.key(5), 2, jnp.float64)]
    worst = [wc.plant_with(search.box, search.smooth.plant, jnp.asarray(k)) for k in knots]
    batch = minimax.slotted(train, worst, search.smooth.x0, 3)
    assert jax.tree.leaves(batch.x0s)[0].shape[0] == 4 + 3
    fly = jax.jit(jax.vmap(lambda plant, x0: _flown(plan, plant, x0)))
    batched, without = fly(batch.plants, batch.x0s), fly(train.plants, train.x0s)
    alone = jax.jit(lambda plant, x0: _flown(plan, plant, x0))
    expected = [alone(worst[s % 2], search.smooth.x0) for s in range(3)]
    for name in ("pos_rms", "att_rms_deg", "torque_rms", "rate_peak"):
        np.testing.assert_array_equal(np.asarray(getattr(batched, name)[:4]), np.asarray(getattr(without, name)))
        for s, want in enumerate(expected):
            np.testing.assert_allclose(getattr(batched, name)[4 + s], getattr(want, name), rtol=1e-13, atol=0)
    # the slots differ where their worst cases do, and slot 2 flies worst case 0 again
    position = np.asarray(batched.pos_rms)
    assert position[4] != position[5] and position[6] == position[4]


def _rounds(plan, state=None, checkpoint=None):
    search = plan.search
    return minimax.minimax(
        plan.problem,
        plan.settings,
        search.problem,
        search.settings,
        search.budget,
        minimax.Adversary(rounds=2, slots=3),
        jnp.float64,
        state=state,
        checkpoint=checkpoint,
    )


def test_rounds_resumed_from_a_checkpoint_equal_the_rounds_run_straight(plan):
    kept: list = []
    straight, gains = _rounds(plan, checkpoint=kept.append)
    assert straight.rounds == 2 and [s["round"] for s in straight.searches] == [1, 2]
    assert [r["iteration"] for r in straight.history] == [1, 2] and [r["round"] for r in straight.history] == [1, 2]
    assert kept[-1] is straight and kept[0].rounds == 1
    resumed, resumed_gains = _rounds(plan, state=kept[0])
    np.testing.assert_array_equal(resumed.params, straight.params)
    for a, b in zip(resumed.knots, straight.knots, strict=True):
        np.testing.assert_array_equal(a, b)
    assert [s["worst_cost"] for s in resumed.searches] == [s["worst_cost"] for s in straight.searches]
    strip = lambda history: [{k: v for k, v in r.items() if k != "seconds"} for r in history]
    assert strip(resumed.history) == strip(straight.history)
    assert jax.tree.all(jax.tree.map(lambda a, b: bool(jnp.all(a == b)), resumed_gains, gains))
    # the second round searched against the gains the first one tuned: another seed and other gains
    assert not np.array_equal(straight.knots[0], straight.knots[1])


@pytest.mark.parametrize(
    "sets, line",
    [
        (
            ["tune.adversary.rounds=3"],
            "jaxquad tune: error: tune.adversary.rounds = 3: expected a divisor of tune.iterations = 40",
        ),
        (
            ["tune.adversary.rounds=2", "worst_case.bounds.mass=0", "worst_case.bounds.force=0"],
            "jaxquad tune: error: worst_case.bounds = {mass = 0, force = 0}: expected a bound > 0",
        ),
        (["tune.adversary.slots=0"], "jaxquad tune: error: tune.adversary.slots = 0: expected"),
        (
            ["tune.adversary.rounds=2", "tune.phi_start=1.0"],
            "jaxquad tune: error: tune.phi_start = 1.0: expected none with tune.adversary.rounds = 2",
        ),
    ],
)
def test_bad_adversary_settings_are_one_line_before_anything_is_traced(sets, line, tmp_path, capsys, monkeypatch):
    seen: list = []
    listener = lambda name, _seconds, **_: seen.append(name) if name.startswith(COMPILE_EVENTS) else None
    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        args = [*SETS, "--config", STUDY, *(a for s in sets for a in ("--set", s)), "--out", tmp_path / "out"]
        code, lines = _main(capsys, "tune", *args)
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
    assert code == 2 and len(lines) == 1 and lines[0].startswith(line), lines
    assert seen == [] and not (tmp_path / "out").exists()


@pytest.mark.slow
def test_the_command_writes_a_summary_that_holds_together_and_resumes_to_the_same_gains(tmp_path, capsys, monkeypatch):
    """``jaxquad tune`` with ``[tune.adversary]``: interrupted after its first round and resumed, it
    ends with the gains of an uninterrupted run, and its summary is its searches' and studies'."""
    import json

    from jaxquad.app import minimax_study, worst_case_study

    sets = [a for key, value in TINY.items() for a in ("--set", f"{key}={value!r}".replace("'", '"'))]
    args = [*SETS, "--config", STUDY, *sets, "--set", "tune.adversary.searches=2", "--x64"]
    code, lines = _main(capsys, "tune", *args, "--out", tmp_path / "straight")
    assert code == 0, lines
    save = worst_case_study.Checkpoints.save

    def save_then_stop(self, state):
        save(self, state)
        raise KeyboardInterrupt

    monkeypatch.setattr(worst_case_study.Checkpoints, "save", save_then_stop)
    code, lines = _main(capsys, "tune", *args, "--out", tmp_path / "resumed")
    assert code == 130 and (tmp_path / "resumed" / minimax_study.ROUNDS).exists()
    monkeypatch.setattr(worst_case_study.Checkpoints, "save", save)
    code, lines = _main(capsys, "tune", *args, "--out", tmp_path / "resumed", "--resume")
    assert code == 0, lines
    assert not any("round 1/2" in line for line in lines)  # it went on from the second round
    read = lambda folder, name: (tmp_path / folder / name).read_text()
    assert read("resumed", "gains.toml") == read("straight", "gains.toml")
    summary = json.loads(read("straight", "summary.json"))
    assert json.loads(read("resumed", "summary.json"))["tuned"] == summary["tuned"]
    for label in ("default", "tuned"):
        row = summary[label]
        assert len(row["worst_seeds"]) == 2 and row["worst"] == float(np.median(row["worst_seeds"]))
        assert row["samples"] == 4 and row["seeds"] == [0, 1]
    assert summary["worst_ratio"] == summary["tuned"]["worst"] / summary["default"]["worst"]
    assert [r["round"] for r in summary["rounds"]] == [1, 2] and (tmp_path / "straight" / "minimax.png").is_file()
    report = json.loads(read("straight", "report.json"))
    assert report["minimax"] == summary and "minimax.png" in report["figures"]
