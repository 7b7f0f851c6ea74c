"""`jaxquad tune` from a scenario file: errors before compiling, the gains file read back as a
scenario, and one small end-to-end run whose gains `jaxquad simulate --gains` flies."""

import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad.app import io, tune_study
from jaxquad.config import laws, scenario
from jaxquad.config import tune_plan as tune_config
from jaxquad.config.schema import TUNABLE
from jaxquad.studies import tuning as tune


def _doc(*overrides):
    return scenario.load(None, ["tune.bounds.mu1=[1.0, 50.0]", *overrides])


@pytest.mark.parametrize(
    "overrides, error, message",
    [
        (
            ["tune.bounds.k_p=[1.0, 2.0]"],
            scenario.ScenarioError,
            r"^tune.bounds.k_p = \[1.0, 2.0\]: unknown key; accepted keys here: Lambda_hat0, alpha, beta, eps, eta, ",
        ),
        (["tune.learning_rate=0"], scenario.ScenarioError, r"^tune.learning_rate = 0: expected a finite number > 0$"),
        (
            ["tune.learning_rate=-0.01"],
            scenario.ScenarioError,
            r"^tune.learning_rate = -0.01: expected a finite number > 0",
        ),
        (
            ["tune.bounds.mu1=[20.0, 50.0]"],
            tune.TuneError,
            r"^tune.bounds.mu1 = \[20.0, 50.0\]: the gain starts at 10.0, outside; expected 20.0 < value < 50.0$",
        ),
        (["tune.bounds.theta=[0.5, 0.1]"], tune.TuneError, r"^tune.bounds.theta = \[0.5, 0.1\]: expected 0 <= low"),
        (
            ["tune.validation.seed=1"],
            tune.TuneError,
            r"^tune.validation.seed = 1: expected a seed other than "
            r"tune.train.seed = 1 \(validation samples must be held out\)$",
        ),
        (
            ["tune.train.dt=0.007"],
            scenario.ScenarioError,
            r"^\[tune.train\] gives a run that is not accepted: "
            r"integration.dt = 0.007: must divide integration.duration",
        ),
        (["tune.gradient='central'"], scenario.ScenarioError, r"^tune.gradient = 'central': expected one of 'auto', "),
        (
            ["tune.method='newton'"],
            scenario.ScenarioError,
            r"^tune.method = 'newton': expected one of 'adam', 'lbfgs', 'line_search', 'cmaes', 'random', 'hybrid'$",
        ),
        (
            ["tune.method='cmaes'", "tune.starts=3"],
            tune.TuneError,
            r"^tune.starts = 3: expected 1 with a population method$",
        ),
    ],
)
def test_bad_tuning_settings_name_the_key(overrides, error, message):
    with pytest.raises(error, match=message):
        tune_study.check(_doc(*overrides))


def test_a_study_without_tuned_gains_is_refused():
    with pytest.raises(tune.TuneError, match=r"^tune.bounds = \{\}: expected at least one tuned gain"):
        tune_study.check(scenario.load())
    with pytest.raises(
        tune.TuneError,
        match=r"^tune.bounds = \{kp = \[1.0, 2.0\]\}: expected at least one tuned gain "
        r"of controller.kind = 'qabc_qasmc'; accepted: theta, eta, psi_hat0, gamma_m, ",
    ):
        tune_study.check(scenario.load(None, ["tune.bounds.kp=[1.0, 2.0]"]))


def test_only_the_bounds_of_the_scenario_law_are_tuned():
    doc = _doc("tune.bounds.kp=[1.0, 20.0]", "controller.kind='pid'")
    gains = scenario.build(doc, jnp.float64).gains
    assert [b.path for b in tune_config.bounds_of(doc, gains)] == [("kp",)]


def test_a_scenario_without_tune_keys_gives_the_default_settings_and_objective():
    doc = scenario.load()
    assert tune_config.optimizer_settings(doc) == tune.Settings()
    assert tune_config.objective_of(doc) == tune.Objective()


def test_checkpoint_file_gives_back_the_loop_state_bit_for_bit(tmp_path):
    optimizer = tune.make_optimizer(tune.Settings())
    params = {"attitude.mu1": jnp.asarray(0.3, jnp.float32), "position.theta": jnp.asarray([1e-7, -2.5, 3.0])}
    start = tune.StepPoint(params, optimizer.init(params), params, jnp.asarray(np.inf), jnp.asarray(7, jnp.int32))
    strategy = np.frombuffer(b"a pickled strategy \x00\xff", np.uint8)  # a population method's state
    state = tune.LoopState(jnp.asarray([[0.5, -1.0]]), jnp.asarray([0.5, -1.0]), (start, strategy))
    store = tune_study.NpzCheckpoints(tmp_path / "checkpoint.npz")
    assert store.load(state) is None
    history = [{"iteration": 1, "loss": 0.1 + 0.2, "gains": {"attitude.mu1": [1.0, 2.0]}}]
    store.save(tune.Checkpoint(3, state, history))
    like = jax.tree.map(jnp.zeros_like, state)
    iteration, restored, restored_history = store.load(like)
    assert iteration == 3 and restored_history == history
    assert jax.tree.structure(restored) == jax.tree.structure(state)
    for a, b in zip(jax.tree.leaves(restored), jax.tree.leaves(state)):
        assert a.dtype == b.dtype
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


@pytest.mark.parametrize("kind", list(laws.LAWS))
def test_every_tunable_name_resolves(kind):
    """Each law's tunable names name one field of its gains; together they are all of TUNABLE."""
    gains = scenario.build(scenario.load(overrides=[f"controller.kind='{kind}'"]), jnp.float64).gains
    for name in laws.tunable(kind):
        assert tune.resolve(gains, name)[-1] in (name, "lam", "power")
    assert set().union(*(laws.tunable(k) for k in laws.LAWS)) == set(TUNABLE)


def test_gains_file_is_a_scenario_that_rebuilds_the_gains(tmp_path, paper_setup):
    gains = paper_setup.gains
    changed = gains._replace(
        position=gains.position._replace(theta=gains.position.theta * 1.7),
        attitude=gains.attitude._replace(mu1=jnp.asarray(23.5), power=jnp.asarray(0.55)),
    )
    path = tmp_path / "gains.toml"
    io.write_toml(path, tune_config.gains_tables(changed, scenario.load()), "tuned\ngains")
    assert path.read_text().startswith("# tuned\n# gains\n\n[controller.position]\ntheta = [")
    rebuilt = scenario.build(scenario.load(None, (), path), jnp.float64).gains
    for a, b in zip(jax.tree.leaves(rebuilt), jax.tree.leaves(changed)):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-15)
    alone = scenario.build(scenario.load(path), jnp.float64).gains  # a scenario file by itself
    assert float(alone.attitude.mu1) == 23.5


def _cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "jaxquad.app.cli", *args], capture_output=True, text=True, timeout=1200
    )


def test_cli_rejects_bad_tuning_input_in_one_line_before_compiling(tmp_path):
    proc = _cli(
        "tune", "--out", str(tmp_path / "out"), "--set", "tune.bounds.mu1=[1.0, 50.0]", "--set", "tune.learning_rate=0"
    )
    assert proc.returncode == 2
    assert [line for line in proc.stderr.splitlines() if line.strip()] == [
        "jaxquad tune: error: tune.learning_rate = 0: expected a finite number > 0"
    ]
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_tune_command_end_to_end_and_simulate_flies_its_gains(tmp_path):
    """Two iterations on two 1-s samples: the files, the progress lines, the before/after report
    (a run of the validation studies agrees with the validation inside the loop), and the gains
    flown by `jaxquad simulate --gains`."""
    out = tmp_path / "tuned"
    short = [
        "--set",
        "tune.iterations=2",
        "--set",
        "tune.validate_every=1",
        "--set",
        "tune.train.samples=2",
        "--set",
        "tune.validation.samples=2",
        "--set",
        "tune.train.duration=1.0",
        "--set",
        "tune.validation.duration=1.0",
        "--set",
        "metrics.window=0.5",
        "--set",
        "metrics.settle_time=0.5",
        "--set",
        "tune.bounds.mu1=[1.0, 50.0]",
        "--set",
        "tune.learning_rate=0.2",
        "--set",
        "tune.gradient=forward",
    ]
    proc = _cli("tune", "--x64", "--out", str(out), *short)
    assert proc.returncode == 0, proc.stderr
    assert "iteration=2/2" in proc.stderr and "validation at iteration 2: loss=" in proc.stderr
    history = json.loads((out / "history.json").read_text())
    report = json.loads((out / "report.json").read_text())
    assert [r["iteration"] for r in history] == [1, 2]
    assert history[1]["gains"]["attitude.mu1"] != 10.0
    best = min(history, key=lambda r: r["validation"]["loss"])
    assert report["best_iteration"] == best["iteration"]
    tuned = report["validation"]["tuned_flown"]
    np.testing.assert_allclose(tuned["pos_rms_window"], best["validation"]["pos_rms_window"], rtol=1e-6)
    assert set(report["validation"]) == {"default_flown", "tuned_flown", "tuned_smooth"}
    for name in ("loss.png", "gains.png", "envelopes.png", "trajectory.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    mu1 = best["gains"]["attitude.mu1"]
    assert f"mu1 = {mu1!r}" in (out / "gains.toml").read_text()

    flown = tmp_path / "flown"
    proc = _cli(
        "simulate",
        "--x64",
        "--gains",
        str(out / "gains.toml"),
        "--out",
        str(flown),
        "--set",
        "integration.duration=1.0",
        "--set",
        "metrics.window=0.5",
        "--set",
        "metrics.settle_time=0.5",
        "--set",
        "output.figures=false",
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads((flown / "summary.json").read_text())
    assert summary["config"]["controller"]["attitude"]["mu1"] == mu1


def test_the_progress_line_names_its_values_and_gives_the_eta_once_a_compiled_iteration_has_run():
    """The first iteration also compiles, so its line says nothing of an ETA; the next ones
    extrapolate the seconds per iteration since the first; the last has none left."""
    from io import StringIO

    from jaxquad.app.commands import tune as tune_command
    from jaxquad.app.progress import INTERVAL, Line

    stream, now = StringIO(), [0.0]
    report = tune_command._tune_printer(3, Line(stream, lambda: now[0]))
    for iteration, seconds in ((1, 40.0), (2, 41.5), (3, 43.0)):
        report({"iteration": iteration, "loss": 1.0, "grad_norm": 0.5, "seconds": seconds})
        now[0] += INTERVAL
    lines = stream.getvalue().splitlines()
    assert lines[0] == "  iteration=1/3  loss=1  |grad|=0.5  elapsed=40.0 s"
    assert lines[1].endswith("elapsed=41.5 s  ETA=2 s") and lines[2].endswith("elapsed=43.0 s")
