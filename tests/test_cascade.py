"""Exactness identities of the corrected QABC + QASMC laws (docs/paper-deviations.md)."""

import cascade_wiring
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from components import arrays, components

from jaxquad import trajectories
from jaxquad.config import scenario
from jaxquad.controllers import cascade, euler_fts, feedforward, outer_loop, qabc
from jaxquad.math import quaternion as quat
from jaxquad.math.smooth import switch
from jaxquad.plant.dynamics import Command, PlantState, plant_derivative
from jaxquad.sim.rollout import Simulator


@pytest.fixture(scope="module")
def nominal_setup():
    """The paper scenario with the truth set to nominal (m = m0, J = J0)."""
    doc = scenario.load(overrides=["truth.mass.kind='constant'", "truth.inertia.kind='constant'"])
    return scenario.build(doc, jnp.float64)


def _random_states(setup, count, seed):
    """States near the reference (position within 2 m, tilt within 60 deg) at random times."""
    rng = np.random.default_rng(seed)
    states = []
    for _ in range(count):
        t = jnp.asarray(rng.uniform(0.0, 50.0))
        pos = trajectories.position(setup.reference, t) + components(rng.uniform(-2.0, 2.0, 3))
        vel = components(rng.uniform(-1.0, 1.0, 3))
        axis = components(rng.normal(size=3))
        q = quat.from_axis_angle(axis, jnp.asarray(rng.uniform(0.0, 1.0)))
        omega = components(rng.uniform(-0.5, 0.5, 3))
        psi_hat = components(rng.uniform(1.0, 4.0, 3))
        lambda_hat = components(rng.uniform(0.5, 2.0, 3))
        states.append((t, PlantState(pos, vel, q, omega), psi_hat, lambda_hat))
    return states


def test_attitude_command_realises_the_virtual_acceleration(paper_setup):
    """With Q = Q_d (any yaw) and the nominal mass, the plant's v̇ equals F exactly."""
    vehicle = paper_setup.plant.vehicle
    rng = np.random.default_rng(0)
    for _ in range(50):
        accel = rng.uniform([-6, -6, -15], [6, 6, 9.0])
        thrust, q_des = qabc.attitude_command(components(accel), vehicle.mass, vehicle.gravity, "corrected")
        q_des = quat.multiply(q_des, quat.about_z(jnp.asarray(rng.uniform(-3, 3))))
        zero = components(np.zeros(3))
        x = PlantState(zero, zero, q_des, zero)
        xdot = plant_derivative(x, Command(thrust, zero), vehicle.mass, vehicle.inertia, zero, vehicle.gravity)
        np.testing.assert_allclose(arrays(xdot.vel), accel, rtol=0, atol=1e-12)
        np.testing.assert_allclose(float(quat.norm(q_des)), 1.0, atol=1e-14)


def test_sliding_variable_obeys_its_reaching_law(nominal_setup):
    """On the nominal plant, J0 s̄̇ = −μ1 s̄ − Λ̂ ∘ sw(s̄) (eq34 with errata 20, 21), to 1e-10."""
    setup = nominal_setup
    vehicle, gains, ctrl = setup.plant.vehicle, setup.gains, setup.controller
    att = gains.attitude
    checked = 0
    for t, x, psi_hat, lambda_hat in _random_states(setup, 40, seed=1):
        state = ctrl.init(gains)._replace(psi_hat=psi_hat, Lambda_hat=lambda_hat)

        def s_bar_and_field(y, time):
            x, c = y
            command, c_rate, diag = ctrl.step(gains, c, x, setup.reference, time)
            xdot = plant_derivative(x, command, vehicle.mass, vehicle.inertia, components(np.zeros(3)), vehicle.gravity)
            return diag.surface, ((xdot, c_rate), diag)

        s_bar, (ydot, diag) = s_bar_and_field((x, state), t)
        q_err = quat.multiply(quat.conjugate(diag.quat_des), x.quat)
        if np.min(np.abs(np.abs(arrays(q_err.vector)) - float(att.eps))) < 1e-3 or float(diag.guard) > 0:
            continue  # the patch's kink at |q̃_i| = ε, or the guard's, is not differentiable
        _, s_bar_dot = jax.jvp(lambda y, time: s_bar_and_field(y, time)[0], ((x, state), t), (ydot, jnp.ones_like(t)))
        sw = s_bar.map(lambda s: switch(s, "boundary_layer", att.phi))
        expected = -(att.mu1 * s_bar + lambda_hat * sw) / vehicle.inertia
        np.testing.assert_allclose(arrays(s_bar_dot), arrays(expected), rtol=1e-10, atol=1e-10)
        checked += 1
    assert checked >= 30


def test_desired_rate_derivative_ignores_the_omega_dot_entry(paper_setup):
    """ω̇_d needs Ṙ = R[ω]× but never ω̇: changing the ω̇ entry of the oracle's field changes it by 0."""
    setup = paper_setup
    oracle = cascade.CascadeOptions(position=qabc.PositionOptions(feedforward="nested_jvp"))
    desired = lambda *args, **kw: cascade.desired_attitude(setup.plant.vehicle, oracle, *args, **kw)
    rng = np.random.default_rng(2)
    for t, x, psi_hat, _ in _random_states(setup, 10, seed=3):
        y = (x.pos, x.vel, psi_hat, x.quat, x.omega)
        base = desired(setup.gains, y, setup.reference, t)
        other = desired(setup.gains, y, setup.reference, t, omega_dot=components(rng.normal(size=3) * 100.0))
        np.testing.assert_array_equal(arrays(base.omega_des_dot), arrays(other.omega_des_dot))
        assert np.all(np.isfinite(arrays(base.omega_des_dot)))


def test_desired_rates_match_finite_differences_along_a_trajectory(nominal_setup):
    """ω_d = 2 vec(Q_d* ⊗ Q̇_d) and ω̇_d agree with central differences of the logged Q_d, ω_d."""
    import dataclasses

    setup = nominal_setup
    config = dataclasses.replace(setup.config, duration=3.0, metrics_window=1.0, settle_time=0.0)
    traj = Simulator(setup.controller, config).run(setup.gains, setup.plant, setup.reference, setup.x0).trajectory
    h = config.step
    q_des, omega_des = np.asarray(traj.quat_des), np.asarray(traj.omega_des)
    q_dot = (q_des[2:] - q_des[:-2]) / (2 * h)
    conj = q_des[1:-1] * np.array([1.0, -1.0, -1.0, -1.0])
    omega_fd = 2.0 * arrays(quat.multiply(components(conj), components(q_dot)).vector)
    skip = 200  # leave out the first 0.2 s, where the 93° initial error makes Q_d change fastest
    scale = np.max(np.abs(omega_des[skip:]))
    np.testing.assert_allclose(omega_fd[skip:], omega_des[1:-1][skip:], rtol=0, atol=1e-4 * scale)
    k = 1500
    y = tuple(components(a[k]) for a in (traj.pos, traj.vel, traj.estimates.psi_hat, traj.quat, traj.omega))
    des = cascade.desired_attitude(
        setup.plant.vehicle, cascade.CascadeOptions(), setup.gains, y, setup.reference, traj.t[k]
    )
    omega_dot_fd = (omega_des[k + 1] - omega_des[k - 1]) / (2 * h)
    np.testing.assert_allclose(
        arrays(des.omega_des_dot), omega_dot_fd, rtol=0, atol=1e-3 * max(1.0, float(np.max(np.abs(omega_dot_fd))))
    )


@pytest.mark.parametrize("accel", [[0.0, 0.0, 9.8], [0.0, 0.0, 25.0], [30.0, -5.0, 9.0], [1e-9, 0.0, 9.8]])
def test_singularity_guard_gives_bounded_commands(paper_setup, accel):
    """Free fall (F = g e3) and an inverted command give a finite command, a flag and finite gradients."""
    vehicle = paper_setup.plant.vehicle
    opts = qabc.PositionOptions()

    def command(a):
        limited, flag = qabc.limit_virtual_control(a, vehicle.gravity, opts)
        thrust, q_des = qabc.attitude_command(limited, vehicle.mass, vehicle.gravity, "corrected")
        return thrust, q_des, flag

    a = components(accel)
    thrust, q_des, flag = command(a)
    assert float(flag) == 1.0
    assert np.isfinite(float(thrust)) and float(thrust) >= float(vehicle.mass * opts.vertical_margin) - 1e-12
    assert np.all(np.isfinite(arrays(q_des))) and float(q_des.w) >= np.cos(opts.max_tilt / 2) - 1e-12
    jac = jax.jacobian(lambda a: command(a)[1])(a)
    assert all(np.all(np.isfinite(leaf)) for leaf in jax.tree.leaves(jac))


def test_both_cascade_laws_are_made_by_the_combinator(paper_setup, monkeypatch):
    """``qabc_qasmc`` and ``euler_fts`` are ``outer_loop.cascade`` of QABC's position loop into their
    attitude loop, each with its coordinates and its flat state."""
    made = []
    combine = outer_loop.cascade
    monkeypatch.setattr(
        outer_loop,
        "cascade",
        lambda outer, inner, state: made.append((inner.coordinates, state)) or combine(outer, inner, state),
    )
    cascade.qabc_qasmc(paper_setup.plant.vehicle)
    euler_fts.euler_fts(paper_setup.plant.vehicle)
    assert made == [(cascade.QUATERNION, cascade.CascadeState), (euler_fts.EULER, euler_fts.EulerFTSState)]


@pytest.mark.parametrize("method", feedforward.METHODS)
def test_the_combinator_flies_the_hand_wired_cascade_bit_for_bit(method):
    """QABC + QASMC made by ``outer_loop.cascade`` gives the trajectory of the law wired by hand
    (``cascade_wiring``), bit for bit, with adaptive mass, the smooth guard and a turning yaw."""
    position = qabc.PositionOptions(guard="smooth", adapt_mass=True, feedforward=method)
    options = cascade.CascadeOptions(position=position)
    cascade_wiring.assert_same_trajectory(
        "qabc_qasmc",
        lambda vehicle: cascade.qabc_qasmc(vehicle, options),
        lambda vehicle: cascade_wiring.qabc_qasmc(vehicle, options),
    )
