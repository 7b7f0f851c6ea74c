"""The cascaded PID baseline: integral action, the attitude loop's closed-loop rate, the paper scenario."""

import dataclasses
import functools
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from components import components

from jaxquad import trajectories
from jaxquad.config import scenario
from jaxquad.controllers import pid
from jaxquad.math import quaternion as quat
from jaxquad.math.vector import Vector3
from jaxquad.plant import signals, truth_model, vehicle
from jaxquad.plant.dynamics import PlantState
from jaxquad.sim.metrics import named_arrays
from jaxquad.sim.rollout import Plant, SimConfig, rollout

HOVER = (0.0, 0.0, -3.0)


def _at_rest(q):
    """At the hover point with attitude ``q``, at rest."""
    zero = components(np.zeros(3))
    return PlantState(components(HOVER), zero, q, zero)


@functools.cache
def _runner(config):
    """A jitted hover rollout ``(gains, plant, x0) -> Result`` of the PID for the paper's vehicle, one per config."""
    ctrl = pid.pid(vehicle.paper_vehicle())
    return jax.jit(lambda g, plant, x0: rollout(ctrl, config, g, plant, trajectories.setpoint(HOVER), x0))


def _run(gains, plant, x0, config):
    return _runner(config)(gains, plant, x0)


def _default_gains():
    """The scenario file's default PID gains."""
    return scenario.build(scenario.load(overrides=["controller.kind='pid'"]), jnp.float64).gains


@pytest.mark.parametrize("with_integral", [True, False])
def test_integral_removes_the_offset_of_a_constant_mass_mismatch(with_integral):
    """Hover with m = 1.2 m0: the PID settles at e_z = 0, the PD at e_z = g (m/m0 − 1)/kp.

    Level flight keeps R(Q) e3 = e3 exactly, so the plant's z row is v̇_z = g − (m0/m)(g − F_z): at
    rest F_z = −g (m/m0 − 1). Without the integral F_z = −kp e_z gives the offset; with it, e_z → 0
    and ki ξ_z = g (m/m0 − 1).
    """
    veh = vehicle.paper_vehicle()
    excess = 0.2
    truth = truth_model.TruthModel(mass=signals.constant(excess), inertia=signals.per_axis(signals.constant, 0.0))
    gains = _default_gains()
    if not with_integral:
        gains = gains._replace(ki=Vector3.full(0.0, jnp.float64))
    config = SimConfig(dt=0.01, duration=25.0, log_every=10, metrics_window=5.0, settle_time=20.0)
    x0 = _at_rest(quat.about_z(jnp.asarray(0.0)))
    result = _run(gains, Plant(veh, truth), x0, config)
    z_err = float(result.trajectory.pos[-1, 2]) - HOVER[2]
    gravity_excess = float(veh.gravity) * excess  # g (m/m0 − 1)
    if with_integral:
        assert abs(z_err) < 1e-6
        np.testing.assert_allclose(
            float(result.metrics.estimates_final.integral[2]), gravity_excess / float(gains.ki.z), rtol=1e-6
        )
    else:
        np.testing.assert_allclose(z_err, gravity_excess / float(gains.kp.z), rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(result.trajectory.pos[-1, :2]), 0.0, atol=1e-12)


@pytest.mark.parametrize("axis", [0, 2])
def test_attitude_step_decays_like_the_predicted_second_order_system(axis):
    """A 1 mrad rotation about a body axis follows θ̈ = −k_rate (θ̇ + k_att θ) to 1e-7 of θ0.

    Zero position gains make F = p̈_d = 0, so Q_d is the identity whatever the vehicle does and the
    attitude loop runs alone; a rotation about one axis keeps ω on it, so (J ω) × ω = 0. The law
    feeds back 2 sin(θ/2) = θ − θ³/24 + …, so the linear model holds to about θ0²/24 ≈ 4e-8 relative.
    """
    veh = vehicle.paper_vehicle()
    zero = Vector3.full(0.0, jnp.float64)
    gains = _default_gains()._replace(kp=zero, ki=zero, kd=zero)
    angle0 = 1e-3
    direction = np.zeros(3)
    direction[axis] = 1.0
    x0 = _at_rest(quat.from_axis_angle(components(direction), jnp.asarray(angle0)))
    config = SimConfig(dt=0.002, duration=1.5, log_every=5, metrics_window=0.5, settle_time=0.0)
    traj = _run(gains, Plant(veh, truth_model.nominal_truth()), x0, config).trajectory
    q = np.asarray(traj.quat)
    angle = 2.0 * np.arctan2(q[:, 1 + axis], q[:, 0])
    k_att, k_rate = float(gains.k_att[axis]), float(gains.k_rate[axis])
    fast, slow = np.roots([1.0, k_rate, k_rate * k_att])  # θ(0) = θ0, θ̇(0) = 0
    t = np.asarray(traj.t)
    expected = angle0 * (slow * np.exp(fast * t) - fast * np.exp(slow * t)) / (slow - fast)
    np.testing.assert_allclose(angle, np.real(expected), rtol=0, atol=1e-7 * angle0)
    others = [i for i in range(3) if i != axis]
    np.testing.assert_array_equal(q[:, [1 + i for i in others]], 0.0)


def test_default_gains_fly_the_paper_scenario(paper_setup):
    """The default gains fly the paper scenario's first seconds (5.6 m, 100 deg initial error) to the
    metrics stored in ``data/default_gains_float64.json`` (its ``description``: this rollout, under its
    ``config``, from the verified code) to rtol 1e-9; ``psi_hat_final`` is ξ, the integral state."""
    stored = json.loads((Path(__file__).parent / "data" / "default_gains_float64.json").read_text())
    setup = paper_setup
    veh = setup.plant.vehicle
    config = dataclasses.replace(setup.config, log_every=0, **stored["config"])
    ctrl = pid.pid(veh)
    metrics = jax.jit(lambda g: rollout(ctrl, config, g, setup.plant, setup.reference, setup.x0).metrics)(
        _default_gains()
    )
    assert not bool(metrics.diverged)
    named = named_arrays(metrics)
    for name, value in stored["metrics"]["pid"].items():
        np.testing.assert_allclose(np.ravel(named[name]), value, rtol=1e-9, atol=0, err_msg=name)
    assert np.all(np.isfinite(np.asarray(metrics.estimates_final.integral)))  # ξ, the integral state
