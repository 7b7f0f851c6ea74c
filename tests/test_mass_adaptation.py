"""Mass adaptation (D31, ``controller.position.gamma_m``): the reference number of docs/equations.md,
the estimate's convergence to a constant wrong mass, its projection, its gradient, and the paper's loop
left unchanged with γm = 0."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad.config import scenario
from jaxquad.controllers import gains as gain_paths
from jaxquad.sim.rollout import rollout

STEP_MASS = ["truth.mass.kind='step'", "truth.mass.size=0.3", "truth.inertia.kind='constant'"]


def _run(overrides, **config):
    setup = scenario.build(scenario.load(overrides=overrides), jnp.float64)
    cfg = dataclasses.replace(setup.config, **config)
    return setup, rollout(setup.controller, cfg, setup.gains, setup.plant, setup.reference, setup.x0)


def test_reference_number_of_equations_md():
    """γm = 1 on the default scenario: 0.038 m final-window position RMS (±2 %) at a 155 N thrust peak."""
    _, result = _run(["controller.position.gamma_m=1.0"], log_every=0)
    m = result.metrics
    assert not m.diverged
    np.testing.assert_allclose(m.pos_rms_window, 0.038, rtol=0.02)
    np.testing.assert_allclose(m.thrust_peak, 155.0, rtol=0.01)
    assert 0.5 * 3.5 <= float(m.estimates_final.mass_hat) <= 2.0 * 3.5


def test_estimate_converges_to_a_constant_wrong_mass():
    """A true mass 1.3 m0 from t = 0 (no other uncertainty): m̂ → 1.3 m0 and p → p_d, while the paper's
    loop keeps an error (ψ̂ only raises damping)."""
    setup, adaptive = _run(STEP_MASS + ["controller.position.gamma_m=1.0"], duration=40.0, log_every=100)
    _, paper = _run(STEP_MASS, duration=40.0, log_every=0)
    m0 = float(setup.plant.vehicle.mass)
    np.testing.assert_allclose(float(adaptive.metrics.estimates_final.mass_hat), 1.3 * m0, rtol=1e-4)
    assert float(adaptive.metrics.pos_rms_window) < 1e-4 < float(paper.metrics.pos_rms_window)
    logged = np.asarray(adaptive.trajectory.estimates.mass_hat)
    assert logged.shape == adaptive.trajectory.t.shape and logged[0] == m0


def test_projection_keeps_the_estimate_in_range():
    """A rate 10× the default drives m̂ against both bounds in the transient; it leaves [0.5, 2] m0 by at
    most an RK4 step's overshoot (measured: 0.03 kg)."""
    setup, result = _run(["controller.position.gamma_m=10.0"], duration=10.0, log_every=1)
    m0 = float(setup.plant.vehicle.mass)
    logged = np.asarray(result.trajectory.estimates.mass_hat)
    assert logged.min() >= 0.5 * m0 - 0.05 and logged.max() <= 2.0 * m0 + 0.05
    assert np.isclose(logged, 2.0 * m0, atol=0.05).any() and np.isclose(logged, 0.5 * m0, atol=0.05).any()


def test_gradient_with_respect_to_gamma_m_matches_central_differences():
    """d(whole-run position RMS)/dγm by reverse mode equals a central difference to 1e-6 relative."""
    setup = scenario.build(
        scenario.load(
            overrides=[
                "controller.position.gamma_m=0.5",
                "integration.duration=4.0",
                "integration.dt=0.01",
                "metrics.window=1.0",
            ]
        ),
        jnp.float64,
    )
    config = dataclasses.replace(setup.config, log_every=0)
    path = gain_paths.parse(setup.gains, "gamma_m")

    def cost(gamma):
        gains = gain_paths.replace(setup.gains, path, gamma)
        return rollout(setup.controller, config, gains, setup.plant, setup.reference, setup.x0).metrics.pos_rms

    gamma, h = jnp.asarray(0.5), 1e-5
    grad = jax.jit(jax.grad(cost))(gamma)
    central = (cost(gamma + h) - cost(gamma - h)) / (2 * h)
    assert abs(float(grad)) > 1e-3
    np.testing.assert_allclose(grad, central, rtol=1e-6)


@pytest.mark.parametrize("kind", ["qabc_qasmc", "euler_fts"])
def test_gamma_zero_is_the_paper_loop(kind):
    """γm = 0 builds the loop without adaptation: m̂ stays m0 exactly and the metrics equal those of a
    loop built without the key."""
    base = [f"controller.kind='{kind}'", "integration.duration=3.0", "metrics.window=1.0"]
    setup, off = _run(base + ["controller.position.gamma_m=0.0"], log_every=0)
    _, default = _run(base, log_every=0)
    assert float(off.metrics.estimates_final.mass_hat) == float(setup.plant.vehicle.mass)
    for a, b in zip(jax.tree.leaves(off.metrics), jax.tree.leaves(default.metrics)):
        np.testing.assert_array_equal(a, b)


def test_euler_baseline_adapts_its_mass_too():
    """The Euler FTSMC baseline shares QABC's position loop and so its mass adaptation: the final-window
    position RMS on the default scenario drops at least 5× with γm = 1."""
    _, paper = _run(["controller.kind='euler_fts'"], log_every=0)
    _, adaptive = _run(["controller.kind='euler_fts'", "controller.position.gamma_m=1.0"], log_every=0)
    assert not adaptive.metrics.diverged
    assert 5.0 * float(adaptive.metrics.pos_rms_window) < float(paper.metrics.pos_rms_window)
