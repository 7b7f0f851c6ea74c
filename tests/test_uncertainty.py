"""Truth models: each kind's formula, the exact J̇, and the random walk's variance σ² t."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from components import arrays, components
from jaxquad import scenario, uncertainty


def test_kinds_follow_their_formulas():
    t = jnp.asarray(2.0)
    assert float(uncertainty.factor(uncertainty.constant_profile(), t)) == 1.0
    sine = uncertainty.sinusoid_profile(0.2, 0.5, 0.3)
    np.testing.assert_allclose(uncertainty.factor(sine, t), 1 + 0.2 * np.sin(0.5 * 2.0 + 0.3), rtol=1e-15)
    hard = uncertainty.step_profile(1.0, 0.3)
    assert float(uncertainty.factor(hard, jnp.asarray(0.999))) == 1.0
    assert float(uncertainty.factor(hard, jnp.asarray(1.0))) == pytest.approx(1.3)
    smooth = uncertainty.step_profile(1.0, 0.3, rise=0.5)
    np.testing.assert_allclose(uncertainty.factor(smooth, jnp.asarray(1.25)), 1.15, rtol=1e-12)  # midpoint
    slope = jax.grad(lambda s: uncertainty.factor(smooth, s))
    assert float(slope(jnp.asarray(1.0))) == 0.0 and float(slope(jnp.asarray(1.5))) == 0.0  # C¹ ends


def test_inertia_rate_is_the_exact_derivative():
    truth = uncertainty.paper_truth()
    m0, j0 = jnp.asarray(3.5), components([2.0, 2.0, 3.5])
    t, h = jnp.asarray(3.7), 1e-6
    _, _, rate = uncertainty.true_parameters(truth, m0, j0, t)
    _, j_plus, _ = uncertainty.true_parameters(truth, m0, j0, t + h)
    _, j_minus, _ = uncertainty.true_parameters(truth, m0, j0, t - h)
    np.testing.assert_allclose(arrays(rate), arrays((j_plus - j_minus) / (2 * h)), rtol=1e-8)


def test_random_walk_has_variance_sigma_squared_t():
    sigma, horizon, t = 0.05, 100.0, 50.0
    keys = jax.random.split(jax.random.PRNGKey(0), 4000)
    walks = jax.vmap(lambda k: uncertainty.factor(uncertainty.random_walk_profile(k, sigma, horizon), jnp.asarray(t)))(keys)
    assert float(jnp.mean(walks)) == pytest.approx(1.0, abs=0.02)
    # 16 Karhunen–Loève terms keep all but about 1 % of the variance at mid-horizon.
    np.testing.assert_allclose(float(jnp.var(walks)), sigma**2 * t, rtol=0.08)
    start = uncertainty.factor(uncertainty.random_walk_profile(keys[0], sigma, horizon), jnp.asarray(0.0))
    assert float(start) == 1.0


@pytest.mark.parametrize("kind, keys", [("constant", []), ("sinusoid", ["amplitude=0.1", "frequency=1.0"]),
                                        ("step", ["time=5.0", "size=-0.2"]),
                                        ("random_walk", ["sigma=0.02", "seed=3"])])
def test_every_truth_kind_builds_from_a_scenario(kind, keys):
    overrides = [f"truth.inertia.kind='{kind}'"] + [f"truth.inertia.{k}" for k in keys]
    setup = scenario.build(scenario.load(overrides=overrides), jnp.float64)
    inertia = uncertainty.true_parameters(setup.plant.truth, setup.plant.vehicle.mass,
                                          setup.plant.vehicle.inertia, jnp.asarray(10.0))[1]
    assert arrays(inertia).shape == (3,) and np.all(arrays(inertia) > 0)
