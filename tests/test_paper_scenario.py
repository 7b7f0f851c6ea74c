"""The default "paper" scenario reproduces the reference numbers of docs/equations.md, "Reference numbers"
(float64, 100 s, RK4, dt = 1 ms; metrics over the last 10 s, [90, 100) s)."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad.config import scenario
from jaxquad.sim.rollout import Simulator


@pytest.fixture(scope="module")
def paper_and_nominal(paper_setup):
    """One batched run of two samples: the paper's uncertain truth, and the nominal truth."""
    nominal = scenario.build(
        scenario.load(overrides=["truth.mass.kind='constant'", "truth.inertia.kind='constant'"]), jnp.float64
    )
    config = dataclasses.replace(paper_setup.config, log_every=0, metrics_window=10.0, settle_time=60.0)
    sim = Simulator(paper_setup.controller, config, batch_axes=("plant",))
    plants = jax.tree.map(lambda a, b: jnp.stack([a, b]), paper_setup.plant, nominal.plant)
    metrics = sim.run_batch(paper_setup.gains, plants, paper_setup.reference, paper_setup.x0).metrics
    return jax.tree.map(lambda a: np.asarray(a)[0], metrics), jax.tree.map(lambda a: np.asarray(a)[1], metrics)


def test_reference_numbers(paper_and_nominal):
    m, _ = paper_and_nominal
    assert not m.diverged
    assert float(m.guard_fraction) == 0.0  # the singularity guard never acts in this scenario
    np.testing.assert_allclose(m.thrust_peak, 91.04, rtol=0.005)
    np.testing.assert_allclose(m.estimates_final.psi_hat, [3.44, 5.20, 5.93], rtol=0.02)
    np.testing.assert_allclose(m.estimates_final.Lambda_hat, [1.55, 1.33, 1.35], rtol=0.02)
    np.testing.assert_allclose(m.torque_peak, [111.0, 78.0, 38.0], rtol=0.02)
    # Final 10 s to 0.5 % (the per-axis x and y values are given to 1e-4 m: their rounding is the tolerance).
    np.testing.assert_allclose(m.pos_rms_window, 0.3374, rtol=0.005)
    np.testing.assert_allclose(m.pos_rms_window_axis, [0.0068, 0.0156, 0.3370], rtol=0.005, atol=5e-5)
    np.testing.assert_allclose(m.att_rms_window_deg, 0.0319, rtol=0.005)


def test_nominal_truth_converges(paper_and_nominal):
    _, m = paper_and_nominal
    assert not m.diverged
    assert float(m.pos_err_max_settled) < 1e-6
