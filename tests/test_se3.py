"""The geometric SE(3) tracking controller (Lee, Leok & McClamroch 2010): convergence, exact
feed-forward, and the identities its laws rest on."""

import dataclasses
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from components import arrays, components
from jax.test_util import check_grads

from jaxquad import trajectories
from jaxquad.config import scenario
from jaxquad.controllers import qabc, se3
from jaxquad.math import quaternion as quat
from jaxquad.plant import truth_model, vehicle
from jaxquad.plant.dynamics import PlantState, translational_acceleration
from jaxquad.sim.metrics import named_arrays
from jaxquad.sim.rollout import Plant, SimConfig, rollout


@pytest.fixture(scope="module")
def nominal():
    """The paper's vehicle on the nominal plant, the SE(3) controller, its default gains, a figure-8."""
    veh = vehicle.paper_vehicle()
    plant = Plant(veh, truth_model.nominal_truth())
    ref = trajectories.figure8(center=(0.0, 0.0, -3.0), size=(3.0, 1.5), angular_rate=0.5)
    return veh, plant, se3.se3(veh), se3.default_gains(veh, jnp.float64), ref


def _start(ref, offset, tilt_axis, tilt):
    """A state ``offset`` [m] off p_d(0), at ṗ_d(0), tilted by ``tilt`` [rad] about ``tilt_axis``, at rest."""
    t0 = jnp.asarray(0.0)
    pos, vel = trajectories.time_derivatives(lambda s: trajectories.position(ref, s), t0, 1)
    return PlantState(
        pos + components(offset),
        vel,
        quat.from_axis_angle(components(tilt_axis), jnp.asarray(tilt)),
        components(np.zeros(3)),
    )


def _random_states(ref, count, seed):
    """``(y, t)`` with y = (p, v, Q, ω): within 0.5 m and 0.5 m/s of the reference, tilt up to 60 deg."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        t = jnp.asarray(rng.uniform(0.0, 20.0))
        pos, vel = trajectories.time_derivatives(lambda s: trajectories.position(ref, s), t, 1)
        q = quat.from_axis_angle(components(rng.normal(size=3)), jnp.asarray(rng.uniform(0.0, np.radians(60))))
        y = (
            pos + components(rng.uniform(-0.5, 0.5, 3)),
            vel + components(rng.uniform(-0.5, 0.5, 3)),
            q,
            components(rng.uniform(-1.0, 1.0, 3)),
        )
        yield y, t


def test_tracks_a_figure8_exponentially_on_the_nominal_plant(nominal):
    """From 0.52 m off a figure-8 (and 20 deg tilted), the error is below 1e-6 m over [20, 25] s."""
    _veh, plant, ctrl, gains, ref = nominal
    x0 = _start(ref, [0.3, -0.3, 0.3], [1.0, 1.0, 0.0], np.radians(20.0))
    config = SimConfig(dt=0.01, duration=25.0, log_every=0, metrics_window=5.0, settle_time=20.0)
    metrics = jax.jit(lambda g: rollout(ctrl, config, g, plant, ref, x0).metrics)(gains)
    assert not bool(metrics.diverged)
    assert float(metrics.pos_err_max_settled) < 1e-6
    assert float(metrics.att_max_window_deg) < 1e-5


def test_desired_rates_match_central_differences_along_the_nominal_field(nominal):
    """ω_d and ω̇_d equal central differences of Q_d and ω_d along ẏ = f(y, t), h = 1e-5, to 1e-6."""
    veh, _, _, gains, ref = nominal
    opts, h = qabc.GuardOptions(), 1e-5

    @jax.jit
    def exact_and_differenced(y, t):
        target = se3.desired_attitude(veh, opts, gains, y, ref, t)
        step = se3.nominal_field(veh, opts, gains, y, ref, t)
        ahead = jax.tree.map(lambda a, b: a + h * b, y, step)
        behind = jax.tree.map(lambda a, b: a - h * b, y, step)
        q_des = lambda y, t: se3.attitude_target(veh, opts, gains, y, ref, t)[0].stack()
        omega_des = lambda y, t: se3.desired_attitude(veh, opts, gains, y, ref, t).omega_des.stack()
        q_des_dot = (q_des(ahead, t + h) - q_des(behind, t - h)) / (2 * h)
        omega_fd = 2.0 * quat.multiply(quat.conjugate(target.quat_des), components(q_des_dot)).vector.stack()
        omega_dot_fd = (omega_des(ahead, t + h) - omega_des(behind, t - h)) / (2 * h)
        return target, omega_fd, omega_dot_fd

    checked = 0
    for y, t in _random_states(ref, 20, seed=0):
        target, omega_fd, omega_dot_fd = exact_and_differenced(y, t)
        if float(target.guard) > 0:
            continue  # the guard's kink is not differentiable
        omega, omega_dot = arrays(target.omega_des), arrays(target.omega_des_dot)
        np.testing.assert_allclose(omega, omega_fd, rtol=0, atol=1e-6 * max(1.0, np.max(np.abs(omega))))
        np.testing.assert_allclose(omega_dot, omega_dot_fd, rtol=0, atol=1e-6 * max(1.0, np.max(np.abs(omega_dot))))
        checked += 1
    assert checked >= 15


def test_thrust_and_desired_attitude_realise_the_desired_acceleration(nominal):
    """With Q = Q_d, Lee's projected thrust gives v̇ = F exactly on the nominal plant (guarded F too)."""
    veh, _, _, gains, ref = nominal
    opts = qabc.GuardOptions()
    rng = np.random.default_rng(1)
    for y, t in _random_states(ref, 20, seed=2):
        pos, vel, q, omega = y
        pos = pos + components(rng.uniform(-3.0, 3.0, 3))  # large errors reach the guard
        q_des, _ = se3.attitude_target(veh, opts, gains, (pos, vel, q, omega), ref, t)
        _, (thrust, accel, _, _) = se3.attitude_target(veh, opts, gains, (pos, vel, q_des, omega), ref, t)
        vel_dot = translational_acceleration(q_des, thrust, veh.mass, veh.gravity)
        np.testing.assert_allclose(arrays(vel_dot), arrays(accel), rtol=0, atol=1e-12)


def test_rotation_error_is_the_vee_of_the_skew_part():
    """e_R = 2 q̃0 q̃ equals ½ (R_dᵀR − RᵀR_d)^∨ for random attitudes."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        q = quat.normalize(components(rng.normal(size=4)))
        q_des = quat.normalize(components(rng.normal(size=4)))
        rot, rot_des = np.asarray(quat.rotation_matrix(q)), np.asarray(quat.rotation_matrix(q_des))
        skew = 0.5 * (rot_des.T @ rot - rot.T @ rot_des)
        expected = np.array([skew[2, 1], skew[0, 2], skew[1, 0]])
        e_rot = se3.rotation_error(quat.multiply(quat.conjugate(q_des), q))
        np.testing.assert_allclose(arrays(e_rot), expected, rtol=0, atol=1e-14)


@pytest.mark.slow
def test_gradients_of_a_short_rollout_match_finite_differences(nominal):
    """Reverse-mode gradients of a 1 s rollout's loss with respect to every gain pass check_grads.

    check_grads compares ⟨∇L, d⟩ with a central difference along a random d, so a non-finite
    gradient fails it. Forward Euler keeps the reverse pass quick to compile; the controller is the same.
    """
    _veh, plant, ctrl, gains, ref = nominal
    x0 = _start(ref, [0.3, -0.3, 0.3], [1.0, 1.0, 0.0], np.radians(20.0))
    config = SimConfig(dt=0.01, duration=1.0, integrator="euler", log_every=0, metrics_window=1.0, settle_time=0.0)

    @jax.jit
    def loss(g):
        metrics = rollout(ctrl, config, g, plant, ref, x0).metrics
        return metrics.pos_rms + 0.01 * metrics.att_rms_deg

    check_grads(loss, (gains,), order=1, modes=["rev"], eps=1e-5, atol=1e-7, rtol=1e-5)


def test_default_gains_fly_the_paper_scenario():
    """The scenario file's default gains are the design rule's for the paper vehicle, and fly the paper
    scenario's first seconds (5.6 m, 100 deg initial error) to the metrics stored in
    ``data/default_gains_float64.json`` (its ``description``: this rollout, under its ``config``, from
    the verified code) to rtol 1e-9."""
    stored = json.loads((Path(__file__).parent / "data" / "default_gains_float64.json").read_text())
    setup = scenario.build(scenario.load(overrides=["controller.kind='se3'"]), jnp.float64)
    rule = se3.default_gains(setup.plant.vehicle, jnp.float64)
    for field, given in zip(rule, setup.gains):
        np.testing.assert_allclose(np.asarray(field.stack()), np.asarray(given.stack()), rtol=1e-15)
    config = dataclasses.replace(setup.config, log_every=0, **stored["config"])
    metrics = jax.jit(lambda g: rollout(setup.controller, config, g, setup.plant, setup.reference, setup.x0).metrics)(
        setup.gains
    )
    assert not bool(metrics.diverged)
    named = named_arrays(metrics)
    for name, value in stored["metrics"]["se3"].items():
        np.testing.assert_allclose(np.ravel(named[name]), value, rtol=1e-9, atol=0, err_msg=name)
