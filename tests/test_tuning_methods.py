"""The tuning methods (``tune.method``) on a tiny problem (four samples of 2 s at 10 ms, two tuned
gains): each lowers the loss within the bounds and a resumed run of each equals an uninterrupted
one bit for bit; the line search's batched candidates equal candidates scored one by one; K starts
equal K single-start runs; a bad method is refused before anything is compiled."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from components import interrupted_and_resumed
from jax.flatten_util import ravel_pytree

from jaxquad.app.tune_study import NpzCheckpoints
from jaxquad.config import scenario
from jaxquad.config import tune_plan as tune_config
from jaxquad.controllers import gains as gain_paths
from jaxquad.studies import tuning as tune
from jaxquad.studies.tuning import candidates, descent, line_search

SETS = [
    "tune.train.samples=4",
    "tune.validation.samples=4",
    "tune.train.duration=2.0",
    "tune.validation.duration=2.0",
    "tune.train.dt=0.01",
    "integration.dt=0.01",
    "tune.bounds.mu1=[1.0, 50.0]",
    "tune.bounds.gamma1=[1.0, 50.0]",
    "tune.objective.window='run'",
]
SETTINGS = tune.Settings(
    iterations=4, learning_rate=0.2, validate_every=1, checkpoint_every=2, population=4, gradient_samples=2
)


@pytest.fixture(scope="module")
def problem():
    """The paper scenario's tiny tuning problem (module docstring), float64, validated on four other samples."""
    return tune_config.plan(scenario.load(None, SETS), jnp.float64).problem


def _flat(tree):
    return np.asarray(ravel_pytree(tree)[0])


@pytest.mark.slow  # 20 s to 2 minutes a method, most of it compiling
@pytest.mark.parametrize("method", tune.METHODS)
def test_each_method_descends_within_the_bounds_and_resumes_bit_for_bit(problem, method, tmp_path):
    settings = dataclasses.replace(SETTINGS, method=method)
    whole = tune.tune(problem, settings, checkpoints=NpzCheckpoints(tmp_path / "whole.npz"))
    losses = [r.get("best_so_far", r["loss"]) for r in whole.history]
    assert min(losses[1:]) < losses[0]  # the training loss descends (a population: its best so far)
    assert all(r["gradient"] == (r.get("best_so_far") is None) for r in whole.history)
    if method == "hybrid":
        assert [r["gradient"] for r in whole.history] == [False, False, True, True]  # ceil(0.3 · 4) generations
    for bound in problem.bounds:
        value = float(gain_paths.get(whole.best.gains, bound.path))
        assert bound.low < value < bound.high

    # Killed during iteration 3: the last checkpoint is iteration 2's.
    resumed, iterations = interrupted_and_resumed(tune, problem, settings, NpzCheckpoints(tmp_path / "part.npz"))
    assert iterations == list(range(3, settings.iterations + 1))
    np.testing.assert_array_equal(_flat(resumed.final.params), _flat(whole.final.params))
    np.testing.assert_array_equal(_flat(resumed.best.params), _flat(whole.best.params))
    strip = lambda history: [{k: v for k, v in r.items() if k != "seconds"} for r in history]
    assert strip(resumed.history) == strip(whole.history)


@pytest.mark.slow  # about a minute: compiles the batched loss for two shapes
def test_batched_candidates_equal_candidates_one_by_one(problem):
    u0, unravel = ravel_pytree(tune.to_unconstrained(problem.gains, problem.bounds))
    loss = candidates.training_loss(problem)
    d = jnp.asarray([1.0, -0.5], u0.dtype) / jnp.sqrt(1.25)
    steps = line_search.step_factors(4, u0.dtype) * 0.3
    np.testing.assert_array_equal(steps / 0.3, [0.0, 0.5, 1.0, 2.0, 4.0])  # 0, then 2^-1 … 2^2
    points = u0[None] + steps[:, None] * d[None]  # (5, 2)
    train = problem.train
    batched, metrics = jax.jit(candidates.many(loss, unravel))(points, problem.gains, train.plants, train.x0s)
    one = jax.jit(candidates.flat_loss(loss, unravel))
    single = [one(u, problem.gains, train.plants, train.x0s) for u in points]
    np.testing.assert_allclose(batched, [float(v) for v, _ in single], rtol=1e-12, atol=0)
    np.testing.assert_allclose(metrics.pos_rms, np.stack([m.pos_rms for _, m in single]), rtol=1e-12)


@pytest.mark.slow  # about a minute: compiles the gradient of one and of two starts
def test_two_starts_equal_two_single_start_runs(problem):
    u0, unravel = ravel_pytree(tune.to_unconstrained(problem.gains, problem.bounds))
    settings = dataclasses.replace(SETTINGS, starts=2, sigma=0.3)
    points = candidates.starting_points(u0, settings)
    assert points.shape == (2, 2) and np.array_equal(points[0], u0)

    def run(method, params, state):
        losses = []
        for iteration in range(2):
            params, state, record = method.step(params, state, iteration, problem.gains, 0.0)
            losses.append(record.get("losses", [record["loss"]]))
        return params, np.asarray(losses)

    together, losses = run(
        descent.adam(problem, settings, u0, unravel), *descent.adam(problem, settings, u0, unravel).start()
    )
    for k in range(2):
        single = descent.adam(problem, dataclasses.replace(settings, starts=1), points[k], unravel)
        alone, alone_losses = run(single, *single.start())
        np.testing.assert_allclose(together[k], alone[0], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(losses[:, k], alone_losses[:, 0], rtol=1e-12)


def test_a_bad_method_is_refused_before_compiling(problem):
    with pytest.raises(tune.TuneError, match=r"^tune.method = 'newton': expected one of 'adam', 'lbfgs', "):
        tune.tune(problem, dataclasses.replace(SETTINGS, method="newton"))
    with pytest.raises(tune.TuneError, match=r"^tune.safeguard = True: expected false unless tune.method = 'adam'$"):
        tune.tune(problem, dataclasses.replace(SETTINGS, method="line_search", safeguard=True))
    with pytest.raises(scenario.ScenarioError, match=r"^tune.method = 'newton': expected one of 'adam', "):
        tune_config.plan(scenario.load(None, [*SETS, "tune.method='newton'"]), jnp.float64)
