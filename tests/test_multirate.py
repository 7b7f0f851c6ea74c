"""Multi-rate sampled-data control (``integration.rates``): the nested step at one attitude period per
position period is the sampled step to round-off, a scenario of equal rates flies the sampled run
bit for bit, the rollout at 100/500 Hz against a loop written out step by step, its gradient against
central differences in both modes, bad rates refused in one line before anything is traced, and
Monte Carlo, ``compare`` and ``tune`` taking the multi-rate preset unchanged."""

import dataclasses
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_cli_worst_case import COMPILE_EVENTS, _main

import jaxquad as jq
from jaxquad.app import cli, study_dir
from jaxquad.config import scenario as scenario_lib
from jaxquad.config import study_plan
from jaxquad.math import quaternion as quat
from jaxquad.plant import sensors
from jaxquad.sim import closed_loop
from jaxquad.sim.integrators import rk4_step
from jaxquad.sim.metrics import named_arrays
from jaxquad.sim.rollout import rollout

# The crazyflie preset (its position loop at 100 Hz, attitude loop at 500 Hz, over a 1 kHz plant; a
# one-period delay, sensor noise) for 0.2 s; lee434 flies both loops at 500 Hz with no [integration.rates].
SHORT = {"integration.duration": 0.2, "metrics.window": 0.1, "metrics.settle_time": 0.1, "output.trajectory": True}
SINGLE = {"position": 500.0}  # crazyflie's position loop at its attitude rate


def _setup(preset="crazyflie", **rates):
    changes = {**SHORT, **{f"integration.rates.{name}": value for name, value in rates.items()}}
    return scenario_lib.build(jq.load([preset]).with_(changes), jnp.float64)


def _run(setup):
    return rollout(setup.controller, setup.config, setup.gains, setup.plant, setup.reference, setup.x0)


def test_the_nested_step_of_one_attitude_period_is_the_sampled_step_to_round_off():
    """The same operations in another program: XLA fuses the two differently, and a few values differ
    in their last bit (measured: at most 3e-16 relative over 40 periods). The scenario of equal rates
    flies the sampled step itself (below), bit for bit."""
    setup = _setup(**SINGLE)
    assert setup.config.attitude_steps == 1 and setup.config.delay_steps == 1 and setup.plant.sensors is not None
    loop = closed_loop.ClosedLoop(setup.controller, setup.config, setup.gains, setup.plant, setup.reference)
    noise = lambda k: lambda j: sensors.draw(setup.plant.sensors, k + j, jnp.float64)

    def steps(step):
        def body(y, k):
            t = k.astype(jnp.float64) * setup.config.step
            y, logged = step(loop, noise(k), y, t)
            return y, logged

        return jax.jit(lambda y: jax.lax.scan(body, y, jnp.arange(40)))

    y0 = closed_loop.initial_state(loop, setup.x0)
    sampled = steps(lambda loop, at, y, t: closed_loop._sampled_step(loop, at(0), y, t))(y0)
    nested = steps(closed_loop._multirate_step)(y0)
    for a, b in zip(jax.tree.leaves(sampled), jax.tree.leaves(nested), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-14, atol=1e-15)


def test_equal_rates_fly_the_sampled_run_bit_for_bit():
    """lee434 has no [integration.rates]: its sampled mode as it was before the rates existed."""
    given, default = _run(_setup("lee434", position=500.0, attitude=500.0)), _run(_setup("lee434"))
    assert np.shape(given.trajectory.pos) == np.shape(default.trajectory.pos) == (100, 3)
    for a, b in zip(jax.tree.leaves(given), jax.tree.leaves(default), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def _written_out(setup, periods: int):
    """The multi-rate loop step by step in Python: each position period, the position loop on the
    measured state, its outputs held; five attitude periods, each the attitude loop on the held values
    and its own measurement, its command delayed one attitude period and held over two RK4 plant steps,
    its Λ̂ by Euler over 2 ms; then ψ̂, m̂ by Euler over 10 ms; the quaternion renormalised. Returns
    the plant state at the start of each period and the final controller state."""
    config, plant = setup.config, setup.plant
    outer, inner = setup.controller.loops
    loop = closed_loop.ClosedLoop(setup.controller, config, setup.gains, plant, setup.reference)
    field = lambda command: lambda x, t: closed_loop.plant_field(loop, x, command, t)
    plant_step = jax.jit(lambda x, command, t: rk4_step(field(command), x, t, config.dt)[0])
    outer, inner = jax.jit(outer), jax.jit(inner)
    measured = lambda x, index: sensors.apply(sensors.draw(plant.sensors, index, jnp.float64), x)
    x, c = setup.x0, setup.controller.init(setup.gains)
    queue = [setup.controller.step(setup.gains, c, x, setup.reference, jnp.float64(0.0))[0]]
    starts = []
    for k in range(periods):
        starts.append(x)
        t = k * 0.01
        held, outer_rate = outer(setup.gains, c, measured(x, 5 * k), setup.reference, jnp.float64(t))
        for j in range(5):
            command, inner_rate, _ = inner(setup.gains, c, measured(x, 5 * k + j), held)
            queue.append(command)
            applied = queue.pop(0)
            for i in range(2):
                x = plant_step(x, applied, jnp.float64(t + j * 0.002 + i * 0.001))
            c = c._replace(
                **{
                    name: jax.tree.map(lambda a, r: a + 0.002 * r, getattr(c, name), rate)
                    for name, rate in inner_rate.items()
                }
            )
        c = c._replace(
            **{
                name: jax.tree.map(lambda a, r: a + 0.01 * r, getattr(c, name), rate)
                for name, rate in outer_rate.items()
            }
        )
        x = x._replace(quat=quat.normalize(x.quat))
    return starts, c


def test_the_rollout_at_100_and_500_hz_is_the_loop_written_out():
    setup = _setup(position=100.0)
    assert (setup.config.control_substeps, setup.config.attitude_steps, setup.config.step) == (2, 5, 0.01)
    result = _run(setup)
    starts, final = _written_out(setup, 20)
    logged = np.asarray(result.trajectory.pos)
    assert logged.shape[0] == 20
    for k, x in enumerate(starts):
        np.testing.assert_allclose(logged[k], np.asarray([x.pos.x, x.pos.y, x.pos.z]), rtol=0, atol=1e-12)
    for name in ("psi_hat", "Lambda_hat"):
        got = np.ravel(jax.tree.leaves(getattr(result.metrics.estimates_final, name)))
        want = np.ravel(jax.tree.leaves(getattr(final, name)))
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-15)
    # and the rates matter: the run differs from the single-rate one
    single = _run(_setup(**SINGLE))
    assert float(single.metrics.pos_rms) != float(result.metrics.pos_rms)


def test_the_gradient_through_the_held_loops_matches_central_differences_in_both_modes():
    """A gain of each loop, θ_x of the position loop (held over 10 ms) and μ1 of the attitude loop (2 ms):
    reverse and forward mode against central differences, with the tolerances of ``test_gradients``."""
    setup = _setup(position=100.0)
    g = setup.gains

    def loss(params):
        position = g.position._replace(theta=g.position.theta._replace(x=params[0]))
        gains = g._replace(position=position, attitude=g.attitude._replace(mu1=params[1]))
        return rollout(setup.controller, setup.config, gains, setup.plant, setup.reference, setup.x0).metrics.pos_rms

    params = jnp.stack([g.position.theta.x, g.attitude.mu1])
    grad = jax.jit(jax.grad(loss))(params)
    slopes = jax.jit(jax.vmap(lambda e: jax.jvp(loss, (params,), (e,))[1]))(jnp.eye(2, dtype=params.dtype))
    steps = 1e-5 * jnp.diag(jnp.abs(params))
    values = np.asarray(jax.jit(jax.vmap(loss))(jnp.concatenate([params + steps, params - steps])))
    fd = (values[:2] - values[2:]) / (2 * np.diag(np.asarray(steps)))
    assert np.all(np.abs(fd) > 1e-6)
    np.testing.assert_allclose(np.asarray(grad), fd, rtol=1e-4)
    np.testing.assert_allclose(np.asarray(slopes), fd, rtol=1e-4)
    np.testing.assert_allclose(np.asarray(slopes), np.asarray(grad), rtol=1e-8)


@pytest.mark.parametrize(
    "sets, line",
    [
        (
            ["integration.rates.position=100"],
            "jaxquad simulate: error: integration.rates.position = 100: expected none with integration.mode = "
            "'continuous'",
        ),
        (
            ["integration.mode='sampled'", "integration.control_dt=0.002", "integration.rates.position=300"],
            "jaxquad simulate: error: integration.rates.position = 300: expected the attitude rate 500 Hz divided by "
            "a whole number",
        ),
        (
            ["integration.mode='sampled'", "integration.control_dt=0.002", "integration.rates.attitude=250"],
            "jaxquad simulate: error: integration.rates.attitude = 250: expected 1/integration.control_dt = 500",
        ),
        (
            [
                "integration.mode='sampled'",
                "integration.control_dt=0.002",
                "integration.rates.position=100",
                "controller.kind='pid'",
            ],
            "jaxquad simulate: error: integration.rates.position = 100: controller.kind = 'pid' has no position and "
            "attitude loops apart",
        ),
    ],
)
def test_bad_rates_are_one_line_before_anything_is_traced(sets, line, tmp_path, capsys):
    seen: list = []
    listener = lambda name, _seconds, **_: seen.append(name) if name.startswith(COMPILE_EVENTS) else None
    jax.monitoring.register_event_duration_secs_listener(listener)
    try:
        args = [a for s in sets for a in ("--set", s)]
        code, lines = _main(capsys, "simulate", *args, "--out", tmp_path / "out")
    finally:
        jax.monitoring.unregister_event_duration_listener(listener)
    assert code == 2 and len(lines) == 1 and lines[0].startswith(line), lines
    assert seen == []


def test_the_multi_rate_config_is_what_the_rates_say():
    config = _setup(position=100.0).config
    assert dataclasses.astuple(config)[:6] == (0.001, 0.2, "rk4", "sampled", 2, 5)
    assert config.n_steps == 20 and config.delay_steps == 1


def test_a_monte_carlo_study_at_100_and_500_hz_is_its_samples_flown_one_by_one():
    """Monte Carlo takes the multi-rate preset unchanged: each sample of the batched study, flown alone."""
    changes = {**SHORT, "montecarlo.samples": 3, "montecarlo.record_every": 0.1, "output.trajectory": False}
    loaded = jq.load(["crazyflie"]).with_(changes)
    result = study_dir.run(loaded, None, jnp.float64, figures=False)
    setup = scenario_lib.build(loaded, jnp.float64)
    assert setup.config.attitude_steps == 5
    simulator = jq.Simulator(setup.controller, dataclasses.replace(setup.config, log_every=0))
    for k in range(3):
        one = study_plan.sample_setup(loaded, setup, k)
        metrics = simulator.run(one.gains, one.plant, one.reference, one.x0).metrics
        for name, value in named_arrays(metrics).items():
            np.testing.assert_allclose(value, result.columns[name][k], rtol=0, atol=1e-12, err_msg=f"{k}: {name}")
    assert len(set(np.round(result.columns["pos_rms"], 12))) == 3  # the samples differ


@pytest.mark.slow
def test_compare_and_tune_take_the_multi_rate_preset_unchanged(tmp_path):
    """``jaxquad compare`` and ``jaxquad tune`` on the preset at 100/500 Hz, cut short: both finish, the
    tuning at the rates it was given (its run.json), and the compared rows fly the multi-rate loop
    (slow: 2.5 min, most of it compiling the multi-rate gradient and the validation studies)."""
    short = ["--set", "integration.duration=1.0", "--set", "metrics.window=0.5", "--set", "metrics.settle_time=0.5"]
    tune = [
        *("--set", "tune.iterations=2", "--set", "tune.validate_every=2", "--set", "tune.checkpoint_every=2"),
        *("--set", "tune.train.samples=2", "--set", "tune.train.duration=0.5", "--set", "tune.validation.samples=2"),
    ]
    argv = ["tune", "--config", "crazyflie", "--config", "tuning/crazyflie/tune.toml", *short, *tune]
    assert cli.main([*argv, "--out", str(tmp_path / "tune")]) == 0
    run = json.loads((tmp_path / "tune" / "run.json").read_text())
    assert run["settings"]["integration.rates.position"] == 100.0
    report = json.loads((tmp_path / "tune" / "report.json").read_text())
    assert report["validation"]["tuned_flown"]["diverged"] == 0
    preset = (Path(jq.__file__).parent / "config" / "scenarios" / "crazyflie.toml").read_text()
    for key, value in (("duration = 30.0", "duration = 1.0"), ("window = 10.0", "window = 0.5")):
        assert key in preset
        preset = preset.replace(key, value)
    (tmp_path / "crazyflie_1s.toml").write_text(preset.replace("settle_time = 5.0", "settle_time = 0.5"))
    compared = ["compare", "--controllers", "qabc_qasmc", "euler_fts", "--samples", "2"]
    compared += ["--scenarios", str(tmp_path / "crazyflie_1s.toml"), "--out", str(tmp_path / "compare")]
    assert cli.main(compared) == 0
    rows = json.loads((tmp_path / "compare" / "comparison.json").read_text())
    assert "qabc_qasmc" in json.dumps(rows) and "euler_fts" in json.dumps(rows)
