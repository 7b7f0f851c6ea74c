"""The smooth singularity guard (``controller.position.guard = "smooth"``, what tuning flies): C² where
it engages, so that ω_d, ω̇_d and a tuning loss along a line through the guard-active region have no
jumps, while the hard guard's do."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from components import components

from jaxquad.config import scenario
from jaxquad.controllers import cascade, qabc, thrust_vector
from jaxquad.controllers import gains as gain_paths
from jaxquad.math import smooth
from jaxquad.sim.rollout import rollout


def test_soft_cap_is_the_identity_below_its_band_and_c2_at_its_onset():
    cap, width = 3.0, 0.5
    x = jnp.linspace(-5.0, cap - width, 101)
    np.testing.assert_array_equal(smooth.soft_cap(x, cap, width), x)
    capped = np.asarray(smooth.soft_cap(jnp.linspace(cap - width, 50.0, 101), cap, width))
    assert np.all(capped <= cap) and np.all(np.diff(capped) >= 0.0)  # increasing, at most the cap
    d1 = jax.grad(lambda v: smooth.soft_cap(v, cap, width))
    d2 = jax.grad(d1)
    d3 = jax.grad(d2)
    onset, h = cap - width, 1e-7
    for derivative, expected in ((d1, 1.0), (d2, 0.0)):
        np.testing.assert_allclose([derivative(onset - h), derivative(onset + h)], expected, atol=1e-6)
    np.testing.assert_allclose(d3(onset + h), -2.0 / width**2, rtol=1e-6)  # the third derivative jumps
    assert float(d3(onset - h)) == 0.0


def _vertical_line(paper_setup, guard):
    """``(rates(s), s_on)``: (ω_d, ω̇_d) stacked (6,) at the view ``y0 + s e_vz`` (v_z shifted by s), where
    F_z is linear in s, and the s at which F_z reaches the guard's onset (g − δ − width, or g − δ)."""
    setup = paper_setup
    options = cascade.CascadeOptions(position=qabc.PositionOptions(guard=guard))
    t = jnp.asarray(1.0)
    psi_hat, omega = components([2.0, 2.0, 2.0]), components([0.1, -0.2, 0.05])

    def view(s):
        return (
            setup.x0.pos,
            components([0.3, -0.2, 0.0]) + components([0.0, 0.0, 1.0]) * s,
            psi_hat,
            setup.x0.quat,
            omega,
        )

    def accel_z(s):
        motion = thrust_vector.reference_motions(setup.reference, t)[0]
        return qabc.virtual_control_at(setup.gains.position, "backstepping", view(s), motion)[0].z

    def rates(s):
        des = cascade.desired_attitude(setup.plant.vehicle, options, setup.gains, view(s), setup.reference, t)
        return jnp.stack([*des.omega_des, *des.omega_des_dot])

    opts, vehicle = options.position, setup.plant.vehicle
    onset = vehicle.gravity - opts.vertical_margin - (opts.guard_width if guard == "smooth" else 0.0)
    a0, slope = accel_z(0.0), accel_z(1.0) - accel_z(0.0)
    return jax.jit(rates), (onset - a0) / slope


@pytest.mark.parametrize("guard", ["smooth", "hard"])
def test_desired_rates_are_continuous_where_the_smooth_guard_engages(paper_setup, guard):
    """Across F_z's onset, ω_d and ω̇_d change by O(h) with the smooth guard; the hard guard's jump."""
    rates, s_on = _vertical_line(paper_setup, guard)
    gaps = [float(jnp.max(jnp.abs(rates(s_on + h) - rates(s_on - h)))) for h in (1e-3, 1e-5)]
    if guard == "smooth":
        assert gaps[1] < 2e-2 * gaps[0] + 1e-10  # shrinks with h (measured: 100x for 100x smaller h)
    else:
        assert gaps[1] > 0.5 * gaps[0] > 1e-2  # a jump: it does not shrink


def _loss_line(guard, scales):
    """A tuning loss (whole-run position RMS + 0.02 ‖torque RMS‖) along θ ↦ s θ, 3 s at 10 ms, with the
    tilt limit at 40° so that the guard engages in a third of the steps."""
    overrides = [
        f"controller.position.guard='{guard}'",
        "controller.position.max_tilt_deg=40.0",
        "controller.attitude.switching='tanh'",
        "integration.duration=3.0",
        "integration.dt=0.01",
        "metrics.window=1.0",
        "metrics.settle_time=0.0",
    ]
    setup = scenario.build(scenario.load(overrides=overrides), jnp.float64)
    config = dataclasses.replace(setup.config, log_every=0)
    path = gain_paths.parse(setup.gains, "theta")

    def loss(scale):
        gains = gain_paths.replace(setup.gains, path, gain_paths.get(setup.gains, path) * scale)
        m = rollout(setup.controller, config, gains, setup.plant, setup.reference, setup.x0).metrics
        return m.pos_rms + 0.02 * jnp.linalg.norm(m.torque_rms), m.guard_fraction

    return jax.jit(jax.vmap(loss))(scales)


def test_a_tuning_loss_through_the_guard_active_region_has_no_jumps():
    """Along 101 points of ±1 % of θ, with the guard acting in 30–40 % of the steps: the smooth guard's
    second differences stay at the smooth-curve level (measured max 4.5e-7), the hard guard's loss jumps
    (first differences up to 0.12 where the count of guarded steps changes)."""
    scales = jnp.linspace(0.99, 1.01, 101)
    smooth_loss, smooth_guard = _loss_line("smooth", scales)
    hard_loss, _ = _loss_line("hard", scales)
    assert float(jnp.min(smooth_guard)) > 0.2
    second = np.abs(np.diff(np.asarray(smooth_loss), 2))
    assert second.max() < 1e-5 * float(jnp.mean(smooth_loss))
    assert np.abs(np.diff(np.asarray(hard_loss))).max() > 1e-2
