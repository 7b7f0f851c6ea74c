"""Signals, truth models and disturbances: each kind's formula, the exact J̇, the random walk's
variance σ² t, the filtered noise's variance and spectrum, and every kind built from a scenario."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from components import arrays, components

from jaxquad.config import scenario
from jaxquad.math.vector import Vector3
from jaxquad.plant import disturbances, signals, truth_model
from jaxquad.plant.dynamics import Command, PlantState, plant_derivative


def test_kinds_follow_their_formulas():
    t = jnp.asarray(2.0)
    assert float(signals.value(signals.constant(0.25), t)) == 0.25
    sine = signals.sinusoid(0.2, 0.5, 0.3, offset=1.0)
    np.testing.assert_allclose(signals.value(sine, t), 1.0 + 0.2 * np.sin(0.5 * 2.0 + 0.3), rtol=1e-15)
    hard = signals.step(1.0, 0.3)
    assert float(truth_model.factor(hard, jnp.asarray(0.999))) == 1.0
    assert float(truth_model.factor(hard, jnp.asarray(1.0))) == pytest.approx(1.3)
    smooth = signals.step(1.0, 0.3, rise=0.5)
    np.testing.assert_allclose(truth_model.factor(smooth, jnp.asarray(1.25)), 1.15, rtol=1e-12)  # midpoint
    slope = jax.grad(lambda s: signals.value(smooth, s))
    assert float(slope(jnp.asarray(1.0))) == 0.0 and float(slope(jnp.asarray(1.5))) == 0.0  # C¹ ends


def test_inertia_rate_is_the_exact_derivative():
    truth = truth_model.paper_truth()
    m0, j0 = jnp.asarray(3.5), components([2.0, 2.0, 3.5])
    t, h = jnp.asarray(3.7), 1e-6
    _, _, rate = truth_model.true_parameters(truth, m0, j0, t)
    _, j_plus, _ = truth_model.true_parameters(truth, m0, j0, t + h)
    _, j_minus, _ = truth_model.true_parameters(truth, m0, j0, t - h)
    np.testing.assert_allclose(arrays(rate), arrays((j_plus - j_minus) / (2 * h)), rtol=1e-8)


def test_random_walk_has_variance_sigma_squared_t():
    sigma, horizon, t = 0.05, 100.0, 50.0
    keys = jax.random.split(jax.random.PRNGKey(0), 4000)
    walks = jax.vmap(lambda k: signals.value(signals.random_walk(k, sigma, horizon), jnp.asarray(t)))(keys)
    assert float(jnp.mean(walks)) == pytest.approx(0.0, abs=0.02)
    # 16 Karhunen–Loève terms keep all but about 1 % of the variance at mid-horizon.
    np.testing.assert_allclose(float(jnp.var(walks)), sigma**2 * t, rtol=0.08)
    assert float(signals.value(signals.random_walk(keys[0], sigma, horizon), jnp.asarray(0.0))) == 0.0


def test_filtered_noise_has_the_dryden_variance_and_correlation():
    """Var = 0.987 σ² (the band's share of ∫Φ), autocorrelation ≈ e^(−|Δ|/τ) of first-order noise."""
    sigma, tau = 2.0, 0.5
    keys = jax.random.split(jax.random.PRNGKey(1), 4000)
    at = lambda t: jax.vmap(lambda k: signals.value(signals.filtered_noise(k, sigma, tau), t))(keys)
    share = 2.0 / np.pi * (np.arctan(signals.NOISE_BAND[1]) - np.arctan(signals.NOISE_BAND[0]))
    for t in (0.0, 7.3):
        np.testing.assert_allclose(float(jnp.var(at(jnp.asarray(t)))), share * sigma**2, rtol=0.08)
    a, b = at(jnp.asarray(3.0)), at(jnp.asarray(3.0 + tau))
    correlation = float(jnp.mean(a * b) / jnp.sqrt(jnp.mean(a * a) * jnp.mean(b * b)))
    assert correlation == pytest.approx(np.exp(-1.0), abs=0.06)


def test_disturbance_enters_the_plant_as_force_over_mass_and_torque():
    force = signals.per_axis(signals.constant, (1.0, -2.0, 3.0))
    torque = signals.per_axis(signals.sinusoid, 0.5, 2.0, (0.0, 1.0, 2.0))
    disturbance = disturbances.Disturbance(force, torque)
    t = jnp.asarray(0.7)
    f, tau = disturbances.at(disturbance, t)
    np.testing.assert_allclose(arrays(tau), 0.5 * np.sin(2.0 * 0.7 + np.arange(3.0)), rtol=1e-15)
    x = PlantState(
        components([0.0, 0.0, -1.0]),
        components([1.0, 0.0, 0.0]),
        components([1.0, 0.0, 0.0, 0.0]),
        components([0.1, -0.2, 0.3]),
    )
    command = Command(jnp.asarray(30.0), components([0.1, 0.2, 0.3]))
    args = (x, command, jnp.asarray(3.5), components([2.0, 2.0, 3.5]), components([0.1, 0.0, -0.1]), jnp.asarray(9.8))
    clean, disturbed = plant_derivative(*args), plant_derivative(*args, external=(f, tau))
    np.testing.assert_allclose(arrays(disturbed.vel - clean.vel), np.array([1.0, -2.0, 3.0]) / 3.5, rtol=1e-14)
    np.testing.assert_allclose(
        arrays((disturbed.omega - clean.omega) * components([2.0, 2.0, 3.5])), arrays(tau), rtol=1e-13
    )


@pytest.mark.parametrize(
    "kind, keys",
    [
        ("constant", []),
        ("sinusoid", ["amplitude=0.1", "frequency=1.0"]),
        ("step", ["time=5.0", "size=-0.2"]),
        ("random_walk", ["sigma=0.02", "seed=3"]),
    ],
)
def test_every_truth_kind_builds_from_a_scenario(kind, keys):
    overrides = [f"truth.inertia.kind='{kind}'"] + [f"truth.inertia.{k}" for k in keys]
    setup = scenario.build(scenario.load(overrides=overrides), jnp.float64)
    inertia = truth_model.true_parameters(
        setup.plant.truth, setup.plant.vehicle.mass, setup.plant.vehicle.inertia, jnp.asarray(10.0)
    )[1]
    assert arrays(inertia).shape == (3,) and np.all(arrays(inertia) > 0)


@pytest.mark.parametrize(
    "kind, keys, expected",
    [
        ("constant", ["value=[1.0, 2.0, 3.0]"], [1.0, 2.0, 3.0]),
        ("sinusoid", ["offset=1.0", "amplitude=2.0", "frequency=0.5"], 1.0 + 2.0 * np.sin(0.5 * 2.0)),
        ("step", ["time=1.0", "size=[4.0, 0.0, -4.0]"], [4.0, 0.0, -4.0]),
        ("gust", ["mean=[0.5, 0.0, 0.0]", "sigma=0.0"], [0.5, 0.0, 0.0]),
    ],
)
def test_every_disturbance_kind_builds_from_a_scenario(kind, keys, expected):
    overrides = [f"disturbance.force.kind='{kind}'"] + [f"disturbance.force.{k}" for k in keys]
    setup = scenario.build(scenario.load(overrides=overrides), jnp.float64)
    force, torque = disturbances.at(setup.plant.disturbance, jnp.asarray(2.0))
    np.testing.assert_allclose(arrays(force), np.broadcast_to(expected, (3,)), rtol=1e-14)
    np.testing.assert_array_equal(arrays(torque), np.zeros(3))
    assert scenario.build(scenario.load(), jnp.float64).plant.disturbance is None
    assert isinstance(force, Vector3)
