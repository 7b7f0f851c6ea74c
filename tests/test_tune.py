"""Gain tuning: the parametrisation, gain names, errors before compiling, CVaR, gradients in both
modes against central finite differences, and a resumed run equal to an uninterrupted one."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from components import arrays, interrupted_and_resumed
from jax.flatten_util import ravel_pytree

from jaxquad.app.tune_study import NpzCheckpoints
from jaxquad.config import scenario
from jaxquad.math.vector import Vector3
from jaxquad.studies import tuning as tune

F64 = jnp.float64
HORIZON = 1.0  # [s]


@pytest.fixture(scope="module")
def problem():
    """Two samples of the paper scenario (the second with a heavier, slower mass oscillation)."""
    setup = scenario.build(scenario.load(), F64)
    config = dataclasses.replace(setup.config, duration=HORIZON, metrics_window=HORIZON, settle_time=0.0, log_every=0)
    second = setup.plant.truth._replace(
        mass=setup.plant.truth.mass._replace(amplitude=jnp.asarray(0.3), frequency=jnp.asarray(0.2))
    )
    stack = lambda *trees: jax.tree.map(lambda *xs: jnp.stack(xs), *trees)
    batch = tune.Batch(stack(setup.plant, setup.plant._replace(truth=second)), stack(setup.x0, setup.x0))
    bounds = (
        tune.Bound(tune.resolve(setup.gains, "mu1"), 1.0, 50.0),
        tune.Bound(tune.resolve(setup.gains, "theta"), 0.05, math.inf),
    )
    return setup, config, batch, bounds


def test_parametrisation_round_trips_and_stays_in_bounds(problem):
    setup, _, _, bounds = problem
    params = tune.to_unconstrained(setup.gains, bounds)
    back = tune.to_gains(params, setup.gains, bounds)
    np.testing.assert_allclose(float(back.attitude.mu1), 10.0, rtol=1e-14)
    np.testing.assert_allclose(arrays(back.position.theta), [0.8, 0.5, 0.4], rtol=1e-14)
    for u in (-40.0, 40.0):
        extreme = jax.tree.map(lambda leaf, u=u: jnp.full_like(leaf, u), params)
        gains = tune.to_gains(extreme, setup.gains, bounds)
        assert 1.0 <= float(gains.attitude.mu1) <= 50.0
        assert np.all(arrays(gains.position.theta) >= 0.05)


def test_gain_names_and_aliases(problem):
    gains = problem[0].gains
    assert tune.resolve(gains, "lambda") == ("attitude", "lam")
    assert tune.resolve(gains, "c1/c2") == ("attitude", "power")
    assert tune.resolve(gains, "psi_hat(0)") == ("position", "psi_hat0")
    assert tune.resolve(gains, "position.theta") == ("position", "theta")
    assert tune.resolve(gains, "gains.attitude.mu1") == ("attitude", "mu1")
    with pytest.raises(tune.TuneError, match=r"^tune.gains = 'kp' names no gain; accepted: position.theta, "):
        tune.resolve(gains, "kp")


@pytest.mark.parametrize(
    "change, message",
    [
        (
            dict(bounds=(("attitude", "mu1"), 20.0, 50.0)),
            r"^tune.bounds.attitude.mu1 = \[20.0, 50.0\]: the gain starts at 10.0, outside",
        ),
        (dict(bounds=(("attitude", "mu1"), 5.0, 1.0)), r"^tune.bounds.attitude.mu1 = \[5.0, 1.0\]: expected 0 <= low"),
        (dict(learning_rate=0.0), r"^tune.learning_rate = 0.0: expected a number > 0"),
        (dict(learning_rate=-1e-3), r"^tune.learning_rate = -0.001: expected a number > 0"),
        (dict(gradient="central"), r"^tune.gradient = 'central': expected one of"),
    ],
)
def test_bad_settings_fail_before_compiling(problem, change, message):
    setup, config, batch, bounds = problem
    if "bounds" in change:
        bounds = (tune.Bound(*change.pop("bounds")),)
    settings = dataclasses.replace(tune.Settings(iterations=1), **change)
    with pytest.raises(tune.TuneError, match=message):
        tune.tune(tune.Problem(setup.controller, config, setup.gains, bounds, setup.reference, batch), settings)


def test_cvar_is_the_mean_of_the_worst_tail():
    costs = jnp.asarray([1.0, 5.0, 2.0, 9.0, 3.0, 7.0, 4.0, 8.0, 6.0, 0.5], F64)
    objective = tune.Objective(aggregate="cvar", alpha=0.7)  # worst ceil(0.3 · 10) = 3
    assert float(tune.aggregate(costs, objective)) == pytest.approx((9.0 + 8.0 + 7.0) / 3.0)
    assert float(tune.aggregate(costs, tune.Objective())) == pytest.approx(float(jnp.mean(costs)))


def test_sample_cost_is_the_weighted_sum_of_its_metrics():
    from jaxquad.sim.metrics import Metrics

    two = lambda a, b: jnp.asarray([a, b], F64)
    three = lambda v: jnp.asarray([v, [0.0, 0.0, 0.0]], F64)
    fields = {name: two(0.0, 0.0) for name in Metrics._fields}
    fields.update(
        pos_rms=two(2.0, 1.0),
        pos_rms_window=two(0.3, 0.1),
        att_rms_window_deg=two(0.5, 0.0),
        torque_rms=three([3.0, 4.0, 0.0]),
        torque_variation_rate=three([0.0, 0.0, 2.0]),
        guard_fraction=two(0.25, 0.0),
        rate_peak=two(15.0, 5.0),
        speed_peak=two(30.0, 10.0),
        diverged=jnp.asarray([True, False]),
    )
    fields.update(att_rms_deg=two(4.0, 1.0))
    objective = tune.Objective(
        position=1.0,
        attitude=2.0,
        transient=0.1,
        effort=0.5,
        chattering=0.25,
        limits=4.0,
        barrier=3.0,
        barrier_onset=0.5,
        divergence=10.0,
        rate_limit=10.0,
        speed_limit=20.0,
        window="final",
    )
    costs = tune.sample_costs(Metrics(**fields), objective)
    # The diverged first sample is scored on its whole run (2.0 m, 4°), whatever the window; the ratios
    # 1.5 (rate) and 1.5 (speed) give B = (1.5 − 0.5)² / 0.5² = 4 each; the second's 0.5 and 0.5, B = 0.
    first = 2.0 + 2 * 4.0 + 0.1 * 2.0 + 0.5 * 5.0 + 0.25 * 2.0 + 4 * 0.25 + 3 * (4.0 + 4.0) + 10.0
    np.testing.assert_allclose(costs, [first, 0.1 + 0.1 * 1.0], rtol=1e-14)
    whole_run = tune.sample_costs(Metrics(**fields), dataclasses.replace(objective, window="run"))
    np.testing.assert_allclose(whole_run, [first, 1.0 + 2 * 1.0 + 0.1 * 1.0], rtol=1e-14)


def test_the_barrier_is_zero_below_its_onset_c1_at_it_and_one_at_the_bound():
    ratios = jnp.linspace(0.0, 0.7, 8)
    np.testing.assert_array_equal(tune.barrier(ratios, 0.7), 0.0)
    assert float(tune.barrier(jnp.asarray(1.0), 0.7)) == pytest.approx(1.0)
    slope = jax.grad(lambda r: tune.barrier(r, 0.7))
    assert float(slope(jnp.asarray(0.7))) == 0.0 and float(slope(jnp.asarray(0.7 + 1e-9))) < 1e-7


def test_phi_is_annealed_geometrically_to_the_flown_value():
    settings = tune.Settings(iterations=5, phi_start=0.8)
    phis = [tune.phi_schedule(settings, 0.05, k) for k in range(5)]
    assert phis[0] == pytest.approx(0.8) and phis[-1] == pytest.approx(0.05)
    np.testing.assert_allclose(np.diff(np.log(phis)), np.log(0.05 / 0.8) / 4)  # equal ratios
    assert tune.phi_schedule(tune.Settings(iterations=5), 0.05, 2) == 0.05  # no annealing by default


def test_safeguard_takes_back_a_step_that_makes_a_sample_diverge():
    start = tune.StepPoint({"u": jnp.asarray(0.5)}, (), {"u": jnp.asarray(1.0)}, jnp.asarray(2.0), jnp.asarray(1))
    worse = tune.StepPoint({"u": jnp.asarray(0.9)}, (), {"u": jnp.asarray(3.0)}, jnp.asarray(9.0), jnp.asarray(2))
    same = lambda a, b: (
        jax.tree.structure(a) == jax.tree.structure(b)
        and all(np.array_equal(x, y) for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)))
    )
    point, scale, rejected = tune.safeguard(start, worse, jnp.asarray(0.5))
    assert rejected and same(point, start) and float(scale) == 0.25
    fine = worse._replace(diverged=jnp.asarray(1))  # a higher loss alone is not a rejection
    point, scale, rejected = tune.safeguard(start, fine, jnp.asarray(0.5))
    assert not rejected and same(point, fine) and float(scale) == 0.5
    point, scale, rejected = tune.safeguard(start, worse, jnp.asarray(0.5), enabled=False)
    assert not rejected and same(point, worse)
    # Start by start: of two starts (a leading axis), only the first takes its step back.
    pair = lambda a, b: jax.tree.map(lambda x, y: jnp.stack([x, y]), a, b)
    point, scale, rejected = tune.safeguard(pair(start, start), pair(worse, fine), jnp.asarray([0.5, 0.5]))
    assert rejected.tolist() == [True, False] and scale.tolist() == [0.25, 0.5]
    assert same(point, pair(start, fine))


@pytest.mark.slow  # about 2 minutes: compiles both gradient modes
def test_forward_and_reverse_gradients_agree_with_finite_differences(problem):
    setup, config, batch, bounds = problem
    objective = tune.Objective(attitude=0.1, aggregate="cvar", alpha=0.5)
    loss = tune.make_loss(setup.controller, config, bounds, objective, setup.reference)
    copies = tune.make_loss(setup.controller, config, bounds, objective, setup.reference, gains_per_sample=True)
    params = tune.to_unconstrained(setup.gains, bounds)
    args = (params, setup.gains, batch.plants, batch.x0s)
    grads = {
        (mode, f is copies): jax.jit(tune.make_gradient(f, params, mode))(*args)[1]
        for mode in ("forward", "reverse")
        for f in (loss, copies)
    }
    flat = lambda tree: ravel_pytree(tree)[0]
    for other in (("forward", False), ("forward", True), ("reverse", False)):
        np.testing.assert_allclose(flat(grads[other]), flat(grads["reverse", True]), rtol=1e-9, atol=1e-12)
    assert jax.jit(copies)(*args)[0] == jax.jit(loss)(*args)[0]  # the same runs, bit for bit
    vector, unravel = ravel_pytree(params)
    value = jax.jit(lambda v: loss(unravel(v), setup.gains, batch.plants, batch.x0s)[0])
    h = 1e-5
    central = np.array([(value(vector + h * e) - value(vector - h * e)) / (2 * h) for e in np.eye(vector.size)])
    np.testing.assert_allclose(flat(grads["reverse", True]), central, rtol=1e-4, atol=1e-8)


@pytest.mark.slow  # about 3 minutes: three tuning runs
def test_resumed_run_ends_with_the_same_gains(problem, tmp_path):
    setup, config, batch, bounds = problem
    settings = tune.Settings(iterations=4, learning_rate=0.1, checkpoint_every=2, validate_every=2)
    task = tune.Problem(setup.controller, config, setup.gains, bounds, setup.reference, batch, validation=batch)
    whole = tune.tune(task, settings, checkpoints=NpzCheckpoints(tmp_path / "whole.npz"))

    # Killed during iteration 3: the last checkpoint is iteration 2's.
    resumed, iterations = interrupted_and_resumed(tune, task, settings, NpzCheckpoints(tmp_path / "part.npz"))
    assert iterations == [3, 4]  # it continued from the checkpoint of iteration 2
    for a, b in zip(jax.tree.leaves(whole.final.params), jax.tree.leaves(resumed.final.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert [r["loss"] for r in whole.history] == [r["loss"] for r in resumed.history]
    assert whole.history[-1]["loss"] < whole.history[0]["loss"]  # it descends
    assert "validation" in whole.history[1] and "validation" not in whole.history[0]
    assert isinstance(whole.final.gains.position.theta, Vector3)
