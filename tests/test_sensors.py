"""Measurement errors: their statistics, exactness at σ = 0, reproducibility, and that a rollout
scores the true state, not the measured one."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from components import arrays, components

from jaxquad.config import scenario
from jaxquad.math import quaternion as quat
from jaxquad.plant import sensors
from jaxquad.plant.dynamics import PlantState
from jaxquad.sim.rollout import Simulator

F64 = jnp.float64
STATE = PlantState(
    components([1.0, 2.0, -3.0]),
    components([0.5, -0.5, 0.1]),
    quat.from_axis_angle(components([1.0, 2.0, 3.0]), jnp.asarray(0.4)),
    components([0.1, 0.2, 0.3]),
)


def _noise(position=0.0, velocity=0.0, attitude=0.0, rate=0.0, seed=0):
    return sensors.SensorNoise(
        *(jnp.asarray(v, F64) for v in (position, velocity, attitude, rate)), key=jax.random.PRNGKey(seed)
    )


def test_zero_sigma_measures_exactly():
    seen = sensors.apply(sensors.draw(_noise(), jnp.asarray(7), F64), STATE)
    for a, b in zip(jax.tree.leaves(seen), jax.tree.leaves(STATE)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_errors_have_the_set_standard_deviations():
    noise = _noise(0.1, 0.2, 0.01, 0.3)
    steps = jnp.arange(20000)
    errors = jax.vmap(lambda k: sensors.draw(noise, k, F64))(steps)
    np.testing.assert_allclose(np.std(arrays(errors.position), axis=0), 0.1, rtol=0.03)
    np.testing.assert_allclose(np.std(arrays(errors.velocity), axis=0), 0.2, rtol=0.03)
    np.testing.assert_allclose(np.std(arrays(errors.rate), axis=0), 0.3, rtol=0.03)
    angles = np.asarray(quat.angle(errors.attitude))  # ≈ ‖δ‖, E‖δ‖² = 3σ²
    np.testing.assert_allclose(np.sqrt(np.mean(angles**2)), np.sqrt(3.0) * 0.01, rtol=0.03)
    # Independent steps, the same draw for the same step.
    same = sensors.draw(noise, jnp.asarray(5), F64)
    np.testing.assert_array_equal(arrays(same.position), arrays(errors.position)[5])
    assert abs(np.corrcoef(arrays(errors.position)[:-1, 0], arrays(errors.position)[1:, 0])[0, 1]) < 0.03


@pytest.fixture(scope="module")
def noisy_and_clean():
    runs = []
    for overrides in (["sensors.position_sigma=0.05", "sensors.attitude_sigma_deg=0.5"], []):
        setup = scenario.build(scenario.load(overrides=overrides), F64)
        config = dataclasses.replace(setup.config, duration=2.0, metrics_window=1.0, settle_time=0.5)
        runs.append(Simulator(setup.controller, config).run(setup.gains, setup.plant, setup.reference, setup.x0))
    return runs


def test_rollout_scores_the_true_state(noisy_and_clean):
    noisy, clean = noisy_and_clean
    traj = noisy.trajectory
    err = np.asarray(traj.pos) - np.asarray(traj.pos_des)
    window = np.asarray(traj.t) >= 1.0 - 1e-9
    np.testing.assert_allclose(noisy.metrics.pos_rms_window, np.sqrt(np.mean(np.sum(err[window] ** 2, 1))), rtol=1e-12)
    true_angle = quat.angle(quat.multiply(quat.conjugate(components(traj.quat_des)), components(traj.quat)))
    np.testing.assert_allclose(np.asarray(traj.att_err), np.asarray(true_angle), rtol=0, atol=1e-12)
    # The noise reaches the loop: the commands differ from the exact-measurement run.
    assert np.max(np.abs(np.asarray(traj.torque) - np.asarray(clean.trajectory.torque))) > 1e-3
    assert not bool(noisy.metrics.diverged)
