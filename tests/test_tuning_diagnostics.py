"""``tune.diagnose`` (``studies.tuning.diagnostics.landscape``) on a tiny problem (two samples of 1 s at
10 ms, two tuned gains), against identities: the scan at step 0 is the loss, its central difference
there is −‖g‖ (forward mode against finite differences), the per-sample gradients average to g
(the mean aggregate), and the cosines are those of the rows with g."""

import jax.numpy as jnp
import numpy as np
import pytest
from jax.flatten_util import ravel_pytree

from jaxquad.config import scenario
from jaxquad.config import tune_plan as tune_config
from jaxquad.studies import tuning as tune
from jaxquad.studies.tuning import candidates

SETS = [
    "tune.train.samples=2",
    "tune.validation.samples=2",
    "tune.train.duration=1.0",
    "tune.validation.duration=1.0",
    "metrics.window=0.5",
    "tune.train.dt=0.01",
    "integration.dt=0.01",
    "tune.bounds.mu1=[1.0, 50.0]",
    "tune.bounds.gamma1=[1.0, 50.0]",
]
H = 1e-4  # the scan's spacing around 0, for its central difference


@pytest.fixture(scope="module")
def problem_and_scan():
    problem = tune_config.plan(scenario.load(None, SETS), jnp.float64).problem
    return problem, tune.landscape(problem, jnp.asarray([-H, 0.0, H]))


def test_the_scan_starts_at_the_loss_and_falls_at_the_gradients_rate(problem_and_scan):
    problem, found = problem_and_scan
    u0, unravel = ravel_pytree(tune.to_unconstrained(problem.gains, problem.bounds))
    value, _ = candidates.flat_loss(candidates.training_loss(problem), unravel)(u0, problem.gains, *problem.train)
    np.testing.assert_allclose(found.losses[1], value, rtol=1e-13)
    slope = (found.losses[2] - found.losses[0]) / (2 * H)
    np.testing.assert_allclose(slope, -found.gradient_norm, rtol=1e-5)
    assert found.losses[2] < found.losses[1] < found.losses[0]
    assert found.diverged.shape == (3,) and not found.diverged.any()


def test_per_sample_gradients_average_to_the_gradient_and_give_the_cosines(problem_and_scan):
    problem, found = problem_and_scan
    assert problem.objective.aggregate == "mean"
    rows, g = found.sample_gradients, found.gradient
    np.testing.assert_allclose(rows.mean(axis=0), g, rtol=1e-12)
    np.testing.assert_allclose(found.gradient_norm, np.linalg.norm(g), rtol=1e-14)
    expected = rows @ g / (np.linalg.norm(rows, axis=1) * np.linalg.norm(g))
    np.testing.assert_allclose(found.cosines, expected, rtol=1e-12)
    halves = rows[0] @ rows[1] / (np.linalg.norm(rows[0]) * np.linalg.norm(rows[1]))
    np.testing.assert_allclose(found.half_cosine, halves, rtol=1e-12)


def test_tune_diagnose_is_a_boolean_key():
    assert scenario.load(None, SETS + ["tune.diagnose=true"]).tune.diagnose is True
    with pytest.raises(scenario.ScenarioError, match=r"^tune.diagnose = 'yes'"):
        scenario.load(None, SETS + ["tune.diagnose='yes'"])
