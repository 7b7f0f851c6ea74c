"""``tune.method = "cmaes"`` and ``"random"``: a population of candidates per iteration, scored on
every training sample in one batched call (``candidates.many``: vmap over candidates and samples).

* CMA-ES (the ``cma`` package): from u0 with step size σ (``Settings.sigma``) in u, P candidates
  per generation (``Settings.population``; default 4 + ⌊3 ln n⌋), x_i = m + σ B D z_i;
* random search: each component of u drawn independently, uniform in its bounds (u = logit of a
  fraction uniform in (0, 1)) for a finite bound, u0 + U(−3, 3) (within a factor e³ of the start)
  for a gain with no upper bound; the first candidate is u0.

The iterate (params, K = 1) is the best candidate so far on the training batch. The strategy
(CMA-ES's mean, covariance, paths and step size, with its own ``numpy`` Generator; random search's
Generator) is kept in the loop's state pickled into a byte array, so that a checkpoint restores it
exactly and a resumed run draws the candidates an uninterrupted one draws, at no replay cost.
"""

from __future__ import annotations

import math
import pickle
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from jaxquad.studies.tuning.candidates import many, training_loss
from jaxquad.studies.tuning.method import Method
from jaxquad.studies.tuning.optimizer import Settings
from jaxquad.studies.tuning.problem import Problem

__all__ = ["Normal", "PopulationState", "RandomSearch", "population", "population_size"]

# The cost a candidate with a non-finite loss is told it has (CMA-ES needs finite values).
NOT_FINITE = 1e6


class Normal:
    """``randn(*shape)`` of CMA-ES drawn from a ``numpy`` Generator that it owns (not NumPy's global
    state), so that a pickled strategy carries its generator's state."""

    def __init__(self, seed: int):
        self.generator = np.random.default_rng(seed)

    def __call__(self, *shape):
        return self.generator.standard_normal(shape)


class RandomSearch:
    """Random search with CMA-ES's ``ask``/``tell`` (module docstring): ``finite`` (n,) marks the
    components with a finite upper bound."""

    def __init__(self, u0, finite, population: int, seed: int):
        self.u0, self.finite, self.population = np.asarray(u0, np.float64), np.asarray(finite, bool), population
        self.generator, self.first = np.random.default_rng(seed), True

    def ask(self):
        shape = (self.population, self.u0.size)
        fraction = self.generator.uniform(1e-6, 1.0 - 1e-6, size=shape)
        spread = self.u0 + self.generator.uniform(-3.0, 3.0, size=shape)
        draws = np.where(self.finite, np.log(fraction) - np.log1p(-fraction), spread)
        if self.first:
            draws[0], self.first = self.u0, False
        return list(draws)

    def tell(self, candidates, costs) -> None:
        """Nothing to learn."""


class PopulationState(NamedTuple):
    """``strategy`` (bytes,) uint8 the pickled strategy and ``best`` () the best training cost so far."""

    strategy: Any
    best: Any


def population_size(settings: Settings, n: int) -> int:
    """P: ``settings.population``, or CMA-ES's default 4 + ⌊3 ln n⌋."""
    return settings.population or 4 + int(3 * math.log(n))


def _finite(problem: Problem, unravel, u0):
    """(n,) bool: the components of u whose gain has a finite upper bound."""
    params = unravel(u0)
    marks = {
        b.name: jax.tree.map(lambda x, b=b: jnp.full_like(x, float(math.isfinite(b.high))), params[b.name])
        for b in problem.bounds
    }
    return np.asarray(ravel_pytree(marks)[0]) > 0.5


def _strategy(problem: Problem, settings: Settings, u0, unravel, kind: str):
    size = population_size(settings, u0.shape[0])
    if kind == "random":
        return RandomSearch(u0, _finite(problem, unravel, u0), size, settings.seed)
    import cma  # the optional dependency group "tuning"

    options = {"seed": settings.seed + 1, "verbose": -9, "popsize": size, "randn": Normal(settings.seed)}
    return cma.CMAEvolutionStrategy(np.asarray(u0, np.float64), settings.sigma, options)


def population(problem: Problem, settings: Settings, u0, unravel, kind: str) -> Method:
    """The Method of CMA-ES (``kind = "cmaes"``) or random search (``"random"``)."""
    score = jax.jit(many(training_loss(problem), unravel))

    def start():
        blob = np.frombuffer(pickle.dumps(_strategy(problem, settings, u0, unravel, kind)), np.uint8)
        return u0[None], PopulationState(blob, jnp.asarray(math.inf, u0.dtype))

    def step(params, state: PopulationState, iteration, base_gains, seconds):
        strategy = pickle.loads(np.asarray(state.strategy).tobytes())
        asked = np.asarray(strategy.ask(), np.float64)  # (P, n)
        values, metrics = score(jnp.asarray(asked, u0.dtype), base_gains, problem.train.plants, problem.train.x0s)
        costs = np.asarray(values, np.float64)
        finite = np.where(np.isfinite(costs), costs, NOT_FINITE)
        strategy.tell(list(asked), finite.tolist())
        i = int(np.argmin(finite))
        best = state.best
        if finite[i] < float(state.best):
            params, best = jnp.asarray(asked[i][None], u0.dtype), values[i]
        record = {
            "loss": float(costs[i]),
            "start": 0,
            "diverged": int(np.sum(np.asarray(metrics.diverged[i]))),
            "gradient": False,
            "best_so_far": float(best),
            "evaluations": int(asked.shape[0]),
        }
        blob = np.frombuffer(pickle.dumps(strategy), np.uint8)
        return params, PopulationState(blob, best), record

    return Method(start, step)
