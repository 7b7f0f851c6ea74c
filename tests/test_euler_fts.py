"""The Euler-angle FTSMC baseline: its reaching law, exact feed-forward, flight, large initial attitudes, gradients."""

import dataclasses
import json
from pathlib import Path

import cascade_wiring
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from components import arrays, components

from jaxquad import trajectories
from jaxquad.config import scenario
from jaxquad.controllers import euler_fts, feedforward, qabc
from jaxquad.math import quaternion as quat
from jaxquad.math.smooth import switch
from jaxquad.plant.dynamics import PlantState, plant_derivative, translational_acceleration
from jaxquad.sim.metrics import named_arrays
from jaxquad.sim.rollout import Simulator, rollout

YAW = ["reference.yaw_rate=0.1", "reference.yaw_amplitude=0.4", "reference.yaw_frequency=0.5"]


@pytest.fixture(scope="module")
def nominal_setup():
    """The paper scenario with a turning yaw reference and the truth set to nominal (m = m0, J = J0)."""
    doc = scenario.load(overrides=["truth.mass.kind='constant'", "truth.inertia.kind='constant'"] + YAW)
    return scenario.build(doc, jnp.float64)


def _default_gains():
    """The scenario file's default gains of the Euler law (the paper scenario's position gains)."""
    return scenario.build(scenario.load(overrides=["controller.kind='euler_fts'"]), jnp.float64).gains


def _random_states(setup, count, seed):
    """States near the reference (position within 2 m, tilt within 57°) at random times, with ψ̂ and k̂."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        t = jnp.asarray(rng.uniform(0.0, 50.0))
        pos = trajectories.position(setup.reference, t) + components(rng.uniform(-2.0, 2.0, 3))
        q = quat.from_axis_angle(components(rng.normal(size=3)), jnp.asarray(rng.uniform(0.0, 1.0)))
        x = PlantState(pos, components(rng.uniform(-1.0, 1.0, 3)), q, components(rng.uniform(-0.5, 0.5, 3)))
        psi_hat, k_hat = components(rng.uniform(1.0, 4.0, 3)), components(rng.uniform(0.2, 2.0, 3))
        yield t, x, euler_fts.EulerFTSState(psi_hat, k_hat, setup.plant.vehicle.mass)


def test_sliding_variable_obeys_its_reaching_law(nominal_setup):
    """On the nominal plant, ṡ = −k_s ∘ s − k̂ ∘ sw(s), by jvp along the true closed-loop field, to 1e-10."""
    setup = nominal_setup
    vehicle = setup.plant.vehicle
    ctrl = euler_fts.euler_fts(vehicle)
    gains = _default_gains()
    att = gains.attitude
    zero = components(np.zeros(3))

    def surface_and_field(y, t):
        x, c = y
        command, c_rate, diag = ctrl.step(gains, c, x, setup.reference, t)
        xdot = plant_derivative(x, command, vehicle.mass, vehicle.inertia, zero, vehicle.gravity)
        return diag.surface, ((xdot, c_rate), diag)

    @jax.jit
    def surface_and_rate(y, t):
        _, (ydot, diag) = surface_and_field(y, t)
        surface, surface_dot = jax.jvp(lambda y, time: surface_and_field(y, time)[0], (y, t), (ydot, jnp.ones_like(t)))
        return surface, surface_dot, diag.guard

    checked = 0
    for t, x, state in _random_states(setup, 30, seed=1):
        surface, surface_dot, guard = surface_and_rate((x, state), t)
        if float(guard) > 0:
            continue  # the guard's kink is not differentiable
        expected = -(att.k_s * surface + state.k_hat * surface.map(lambda s: switch(s, "boundary_layer", att.width)))
        np.testing.assert_allclose(arrays(surface_dot), arrays(expected), rtol=1e-10, atol=1e-10)
        checked += 1
    assert checked >= 25


def test_desired_angle_derivatives_match_central_differences(nominal_setup):
    """η̇_d and η̈_d of feedforward.along agree with central differences (step 1e-4 s, truncation ~1e-7 relative)
    of η_d and η̇_d along the flow of the nominal field."""
    setup = nominal_setup
    vehicle = setup.plant.vehicle
    options = euler_fts.EulerFTSOptions()
    gains = _default_gains()
    desired = jax.jit(lambda y, t: euler_fts.desired_euler(vehicle, options, gains, y, setup.reference, t))

    def field(y, t):
        _, vel, _, q, omega = y
        thrust, vel_err = desired(y, t)[3][:2]
        return (
            vel,
            translational_acceleration(q, thrust, vehicle.mass, vehicle.gravity),
            qabc.psi_hat_rate(gains.position, vel_err),
            quat.kinematics(q, omega),
            omega.map(jnp.zeros_like),
        )

    def flow(y, t, h):  # one RK4 step of the nominal field
        add = lambda y, k, a: jax.tree.map(lambda u, v: u + a * v, y, k)
        k1 = field(y, t)
        k2 = field(add(y, k1, h / 2), t + h / 2)
        k3 = field(add(y, k2, h / 2), t + h / 2)
        k4 = field(add(y, k3, h), t + h)
        return jax.tree.map(lambda u, a, b, c, d: u + h / 6 * (a + 2 * b + 2 * c + d), y, k1, k2, k3, k4), t + h

    h = 1e-4
    for t, x, state in _random_states(setup, 5, seed=2):
        y = (x.pos, x.vel, state.psi_hat, x.quat, x.omega)
        _, eta_dot, eta_ddot, (*_, guard) = desired(y, t)
        assert float(guard) == 0.0
        (eta_p, eta_dot_p, *_), (eta_m, eta_dot_m, *_) = (desired(*flow(y, t, s)) for s in (h, -h))
        np.testing.assert_allclose(
            arrays((eta_p - eta_m) / (2 * h)),
            arrays(eta_dot),
            rtol=0,
            atol=1e-6 * max(1.0, np.max(np.abs(arrays(eta_dot)))),
        )
        np.testing.assert_allclose(
            arrays((eta_dot_p - eta_dot_m) / (2 * h)),
            arrays(eta_ddot),
            rtol=0,
            atol=1e-6 * max(1.0, np.max(np.abs(arrays(eta_ddot)))),
        )


@pytest.fixture(scope="module")
def paper_euler(paper_setup):
    """The default Euler controller and gains for the paper scenario."""
    return euler_fts.euler_fts(paper_setup.plant.vehicle), _default_gains()


def test_default_gains_fly_the_paper_scenario(paper_setup, paper_euler):
    """The paper scenario's first seconds (5.6 m, 100° initial error, ±20 % mass and inertia) give the
    metrics stored in ``data/default_gains_float64.json`` (its ``description``: this rollout, under its
    ``config``, from the verified code) to rtol 1e-9."""
    stored = json.loads((Path(__file__).parent / "data" / "default_gains_float64.json").read_text())
    ctrl, gains = paper_euler
    config = dataclasses.replace(paper_setup.config, log_every=0, **stored["config"])
    m = Simulator(ctrl, config).run(gains, paper_setup.plant, paper_setup.reference, paper_setup.x0).metrics
    assert not bool(m.diverged)
    named = named_arrays(m)
    for name, value in stored["metrics"]["euler_fts"].items():
        np.testing.assert_allclose(np.ravel(named[name]), value, rtol=1e-9, atol=0, err_msg=name)


STARTS = {"170x": ([1.0, 0.0, 0.0], 170.0), "90y": ([0.0, 1.0, 0.0], 90.0), "95y": ([0.0, 1.0, 0.0], 95.0)}


@pytest.fixture(scope="module")
def hard_starts(paper_setup, paper_euler):
    """Metrics of 1 s of the Euler law from large initial attitudes (axis, angle [deg]), with the body-rate
    bound lifted to 1000 rad/s so that a divergence is a non-finite state or a speed past 30 m/s."""
    ctrl, gains = paper_euler
    config = dataclasses.replace(
        paper_setup.config, duration=1.0, metrics_window=0.5, settle_time=0.0, log_every=0, max_rate=1000.0
    )
    sim = Simulator(ctrl, config)
    runs = {}
    for name, (axis, angle) in STARTS.items():
        doc = scenario.load(overrides=[f"initial.attitude_axis={axis}", f"initial.attitude_angle_deg={angle}"])
        runs[name] = sim.run(gains, paper_setup.plant, paper_setup.reference, scenario.build(doc, jnp.float64).x0)
    return {name: res.metrics for name, res in runs.items()}


def test_a_start_at_170_degrees_recovers_only_past_the_body_rate_bound(hard_starts):
    """170° about x: the law turns the vehicle back, but through body rates past the default 15 rad/s bound
    (so the paper scenario's bounds flag it as diverged) and torques over 1000 N m."""
    m = hard_starts["170x"]
    assert not bool(m.diverged) and float(m.att_max_deg) > 170.0
    assert 15.0 < float(m.rate_peak) < 30.0
    assert np.max(np.asarray(m.torque_peak)) > 1e3


def test_a_start_at_gimbal_lock_diverges_at_once(hard_starts):
    """Pitched 90° about y: cos θ ≈ 1e-16, W(η) ≈ 1e16, and the first step's torque (~1e16 N m) is flagged."""
    m = hard_starts["90y"]
    assert bool(m.diverged) and float(m.diverge_time) == 0.0
    assert np.max(np.asarray(m.torque_peak)) > 1e12


def test_a_start_past_90_degrees_pitch_turns_the_long_way(hard_starts):
    """Pitched 95° about y, i.e. η = (180°, 85°, 180°): the per-angle errors near ±180° turn the vehicle away
    (attitude error 128° → 180°), it stays inverted under a growing thrust and passes 30 m/s at about 0.3 s."""
    m = hard_starts["95y"]
    assert bool(m.diverged) and 0.2 < float(m.diverge_time) < 0.4
    assert float(m.att_max_deg) > 179.0 and float(m.rate_peak) < 15.0


@pytest.mark.slow
def test_gradients_with_respect_to_the_attitude_gains_are_finite(paper_setup, paper_euler):
    """Reverse-mode d(final-window position RMS)/d(attitude gains) of a 0.5 s rollout (explicit Euler steps, which
    compile faster than RK4): finite, and not all zero."""
    ctrl, gains = paper_euler
    config = dataclasses.replace(
        paper_setup.config, duration=0.5, metrics_window=0.25, settle_time=0.0, log_every=0, integrator="euler"
    )

    def loss(attitude):
        res = rollout(
            ctrl, config, gains._replace(attitude=attitude), paper_setup.plant, paper_setup.reference, paper_setup.x0
        )
        return res.metrics.pos_rms_window

    grad = jax.jit(jax.grad(loss))(gains.attitude)
    leaves = [np.asarray(leaf) for leaf in jax.tree.leaves(grad)]
    assert all(np.all(np.isfinite(leaf)) for leaf in leaves)
    assert any(np.any(leaf != 0.0) for leaf in leaves)


@pytest.mark.parametrize("method", feedforward.METHODS)
def test_the_combinator_flies_the_hand_wired_law_bit_for_bit(method):
    """QABC + Euler FTSMC made by ``outer_loop.cascade`` gives the trajectory of the law wired by hand
    (``cascade_wiring``), bit for bit, with adaptive mass, the smooth guard and a turning yaw."""
    position = qabc.PositionOptions(guard="smooth", adapt_mass=True, feedforward=method)
    options = euler_fts.EulerFTSOptions(position=position)
    cascade_wiring.assert_same_trajectory(
        "euler_fts",
        lambda vehicle: euler_fts.euler_fts(vehicle, options),
        lambda vehicle: cascade_wiring.euler_fts_law(vehicle, options),
    )
