"""The searches for the worst case, each under the same Budget (wall clock from its own start,
compilation included, and/or a count of iterations), each scoring every candidate on the flown law.

* ``gradient``: R restarts (knots uniform in the box), batched; each iteration scores the R
  iterates on the flown law and takes one Adam step up the smooth surrogate's gradient,
  ``z ← z + Adam(∇_z J_smooth(z))`` (``Problem``). Adam's step is per coordinate and scale-free,
  so a learning rate is an angle in z [rad].
* ``cmaes`` and ``sep_cmaes``: CMA-ES (the ``cma`` package) in z from z = 0 (every knot at the
  box's centre) with step size σ = ``sigma`` [rad] and its default population 4 + ⌊3 ln n⌋;
  ``sep_cmaes`` is its diagonal (separable) variant, whose update costs O(n) rather than O(n²)
  per candidate.
* ``mc_uniform``: batches of knots drawn uniform in the box; batch i from ``fold_in(key(seed), i)``.
* ``mc_families``: batches of the project's own signal families (``families``) sampled on a grid of
  ``FAMILY_KNOTS_PER_SECOND`` knots per second (at least the box's), clipped to the box.

A method is a ``Search``: ``start()`` gives its first ``State`` and ``step(state)`` runs one
iteration (a batch of candidates flown and offered to the best so far). ``run`` steps it until the
Budget is spent. A State holds only NumPy values and bytes (CMA-ES pickled with its own generator,
as ``studies.tuning.population`` keeps it), so a checkpoint of it resumes the search exactly: with a
budget of iterations, a resumed run equals an uninterrupted one bit for bit; with one of seconds, it
has the seconds the interrupted run had left.
"""

from __future__ import annotations

import dataclasses
import math
import pickle
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxquad.plant import signals
from jaxquad.studies.tuning.population import Normal
from jaxquad.studies.worst_case.box import Box, knot_times, uniform, values
from jaxquad.studies.worst_case.problem import Problem, Score, ascent_direction, jit, scores
from jaxquad.studies.worst_case.settings import Settings

__all__ = [
    "FAMILY_KNOTS_PER_SECOND",
    "METHODS",
    "Budget",
    "Found",
    "Search",
    "State",
    "families",
    "family_box",
    "make",
    "run",
    "search",
]

METHODS = ("gradient", "cmaes", "sep_cmaes", "mc_uniform", "mc_families")
FAMILY_KNOTS_PER_SECOND = 4.0
NOT_FINITE = 1e6  # the cost CMA-ES is told for a candidate that diverged (it needs finite values)


class Budget(NamedTuple):
    """``seconds`` of wall clock from the method's start (None: no limit) and ``iterations`` (None: no
    limit): a method stops at the first reached."""

    seconds: float | None = 60.0
    iterations: int | None = None

    def spent(self, seconds: float, iteration: int) -> bool:
        """Whether ``seconds`` spent and ``iteration`` iterations run reach the budget."""
        return (self.seconds is not None and seconds >= self.seconds) or (
            self.iterations is not None and iteration >= self.iterations
        )


class State(NamedTuple):
    """A search's progress (NumPy values and bytes only: it pickles, and resumes exactly).

    Attributes:
        iteration: iterations run.
        seconds: wall clock spent by the iterations run [s], compilation included.
        z: (C, N) the best candidate so far (None before the first); cost, diverged: its score.
        evaluations: candidates flown.
        curve: ((t [s], best cost so far), ...), one point per iteration.
        costs: the ranking values (``Score.key``) of every candidate flown (Monte Carlo), else ().
        inner: the method's own state (the gradient's iterates and Adam state; CMA-ES pickled).
    """

    iteration: int = 0
    seconds: float = 0.0
    z: np.ndarray | None = None
    cost: float = -math.inf
    diverged: bool = False
    evaluations: int = 0
    curve: tuple = ()
    costs: tuple = ()
    inner: Any = None

    @property
    def key(self) -> float:
        """The ranking value of the best so far (``Score.key``: +inf where it diverged; −inf before any)."""
        return -math.inf if self.z is None else float(Score(np.array([self.cost]), np.array([self.diverged])).key()[0])

    def offered(self, z: np.ndarray, score: Score, keep_costs: bool) -> State:
        """This state after the candidates ``z`` (B, C, N) with ``score``: the best kept (diverged
        before any cost), the evaluations counted, their costs kept where ``keep_costs``."""
        keys = score.key()
        i = int(np.argmax(keys))
        state = self
        if keys[i] > self.key:
            state = state._replace(z=np.asarray(z[i]), cost=float(score.cost[i]), diverged=bool(score.diverged[i]))
        costs = (*self.costs, keys) if keep_costs else self.costs
        return state._replace(evaluations=self.evaluations + len(keys), costs=costs)


class Search(NamedTuple):
    """A method: its ``name``, its ``box``, ``start() -> State`` and ``step(State) -> State`` (one
    iteration; ``run`` adds the time and the curve)."""

    name: str
    box: Box
    start: Callable[[], State]
    step: Callable[[State], State]


class Found(NamedTuple):
    """What a search found: its ``method``, ``box`` (``mc_families`` searches a finer one) and final
    ``state`` (the best z, its cost and whether it diverged, the curve, the costs)."""

    method: str
    box: Box
    state: State

    @property
    def z(self) -> np.ndarray:
        assert self.state.z is not None, "a search flies at least one candidate"
        return self.state.z

    @property
    def cost(self) -> float:
        return self.state.cost

    @property
    def diverged(self) -> bool:
        return self.state.diverged

    def knots(self) -> np.ndarray:
        """(C, N) the knot values of the best candidate as the search flew them (``values`` in its
        dtype), as float64."""
        return np.asarray(values(self.box, jnp.asarray(self.z)), np.float64)

    def costs(self) -> np.ndarray:
        """(E,) every candidate's ranking value (Monte Carlo), or an empty array."""
        return np.concatenate(self.state.costs) if self.state.costs else np.zeros((0,))


Progress = Callable[[str, State], None]


def _score(flown, z) -> Score:
    cost, diverged = flown(z)
    return Score(np.asarray(cost, np.float64), np.asarray(diverged))


def _gradient(problem: Problem, settings: Settings, dtype, compiler: Callable) -> Search:
    optimizer = optax.adam(settings.learning_rate)
    direction = ascent_direction(problem)
    flown = scores(problem, compiler)

    shape = (settings.restarts, *problem.box.shape)
    init = jax.vmap(optimizer.init)
    # Adam's state travels as its list of arrays: a program keeps plain arrays (``app.exported``)
    state_tree = jax.tree.structure(jax.eval_shape(init, jax.ShapeDtypeStruct(shape, jnp.dtype(dtype))))

    def step_up(z, opt_leaves):
        _, grad = direction(z)
        with jax.numpy_dtype_promotion("standard"):  # optax's bias correction: a float to an int count
            updates, opt_state = jax.vmap(optimizer.update)(-grad, jax.tree.unflatten(state_tree, opt_leaves), z)
        return z + updates, jax.tree.leaves(opt_state)

    ascend = compiler(step_up, "ascend")

    def start() -> State:
        z = uniform(problem.box, jax.random.key(settings.seed), settings.restarts, dtype)
        return State(inner=jax.tree.map(np.asarray, (z, jax.tree.leaves(init(z)))))

    def step(state: State) -> State:
        z, opt_leaves = state.inner
        state = state.offered(z, _score(flown, z), False)
        return state._replace(inner=jax.tree.map(np.asarray, ascend(z, opt_leaves)))

    return Search("gradient", problem.box, start, step)


def _cmaes(problem: Problem, settings: Settings, dtype, separable: bool, compiler: Callable) -> Search:
    import cma  # the optional dependency group "tuning"

    flown = scores(problem, compiler)
    shape = problem.box.shape

    def start() -> State:
        options = {"seed": settings.seed + 1, "verbose": -9, "CMA_diagonal": separable, "randn": Normal(settings.seed)}
        strategy = cma.CMAEvolutionStrategy(np.zeros(math.prod(shape)), settings.sigma, options)
        return State(inner=pickle.dumps(strategy))

    def step(state: State) -> State:
        strategy = pickle.loads(state.inner)
        asked = np.asarray(strategy.ask(), np.float64)
        z = asked.reshape((-1, *shape)).astype(jnp.dtype(dtype))
        score = _score(flown, jnp.asarray(z))
        strategy.tell(list(asked), list(-np.where(score.diverged, NOT_FINITE, score.cost)))
        return state.offered(z, score, False)._replace(inner=pickle.dumps(strategy))

    return Search("sep_cmaes" if separable else "cmaes", problem.box, start, step)


def families(box: Box, key, count: int, dtype):
    """``count`` draws z (count, C, N) of the project's signal families (``plant.signals``), one family
    per scalar channel, sampled at the knots and clipped to the box: a constant U(−b, b); a sinusoid of
    amplitude U(0, b), ω log-uniform in [0.05, 5] rad/s, phase U(0, 2π); a step of size U(−b, b) at
    U(0, T), rise 0.5 s; a random walk of intensity b/√T · U(0.5, 2) [1/√s]; a gust of σ = b · U(0.2, 1),
    τ log-uniform in [0.3, 10] s."""
    times = jnp.asarray(knot_times(box), dtype)
    horizon = box.horizon

    def one(key, b):
        k = jax.random.split(key, 7)
        u = lambda i, low=0.0, high=1.0: jax.random.uniform(k[i], (), dtype, low, high)
        log_uniform = lambda i, low, high: jnp.exp(u(i, math.log(low), math.log(high)))
        drawn = (
            signals.constant(b * u(1, -1.0, 1.0), dtype),
            signals.sinusoid(b * u(1), log_uniform(2, 0.05, 5.0), u(3, 0.0, 2.0 * math.pi), dtype=dtype),
            signals.step(u(2, 0.0, horizon), b * u(1, -1.0, 1.0), 0.5, dtype),
            signals.random_walk(k[4], b / math.sqrt(horizon) * u(5, 0.5, 2.0), horizon, dtype),
            signals.filtered_noise(k[4], b * u(5, 0.2, 1.0), log_uniform(6, 0.3, 10.0), dtype),
        )
        paths = jnp.stack([jax.vmap(lambda t, s=s: signals.value(s, t))(times) for s in drawn])
        return jnp.arcsin(jnp.clip(paths[jax.random.randint(k[0], (), 0, len(drawn))] / b, -1.0, 1.0))

    keys = jax.random.split(key, count * box.shape[0]).reshape((count, box.shape[0]))
    return jax.vmap(jax.vmap(one), (0, None))(keys, jnp.asarray(box.bound, dtype))


def family_box(box: Box) -> Box:
    """The Box the families are sampled on: at least ``FAMILY_KNOTS_PER_SECOND`` knots per second."""
    knots = max(box.knots, int(math.ceil(FAMILY_KNOTS_PER_SECOND * box.horizon)) + 1)
    return dataclasses.replace(box, knots=knots)


def _monte_carlo(problem: Problem, settings: Settings, dtype, kind: str, compiler: Callable) -> Search:
    box = problem.box if kind == "uniform" else family_box(problem.box)
    flown = scores(problem._replace(box=box), compiler)
    make = uniform if kind == "uniform" else families
    draw = compiler(
        lambda i: make(box, jax.random.fold_in(jax.random.key(settings.seed), i), settings.batch, dtype), f"draw_{kind}"
    )

    def step(state: State) -> State:
        z = draw(state.iteration)
        return state.offered(np.asarray(z), _score(flown, z), True)

    return Search(f"mc_{kind}", box, State, step)


def make(problem: Problem, settings: Settings, dtype, compiler: Callable = jit) -> Search:
    """The Search of ``settings.method`` (``METHODS``) on ``problem``; candidates in ``dtype``; its
    programs compiled by ``compiler(fun, name)`` (default ``problem.jit``: ``jax.jit``)."""
    method = settings.method
    if method == "gradient":
        return _gradient(problem, settings, dtype, compiler)
    if method in ("cmaes", "sep_cmaes"):
        return _cmaes(problem, settings, dtype, method == "sep_cmaes", compiler)
    return _monte_carlo(problem, settings, dtype, method.removeprefix("mc_"), compiler)


def run(
    search: Search,
    budget: Budget,
    state: State | None = None,
    progress: Progress | None = None,
    checkpoint: Callable[[State], None] | None = None,
) -> Found:
    """Step ``search`` from ``state`` (default: its start) until ``budget`` is spent; ``progress`` and
    ``checkpoint`` are called with the state after each iteration."""
    began = time.perf_counter()
    spent = 0.0 if state is None else state.seconds
    state = search.start() if state is None else state
    while not budget.spent(spent + time.perf_counter() - began, state.iteration):
        state = search.step(state)
        seconds = spent + time.perf_counter() - began
        state = state._replace(
            iteration=state.iteration + 1, seconds=seconds, curve=(*state.curve, (seconds, state.cost))
        )
        if progress is not None:
            progress(search.name, state)
        if checkpoint is not None:
            checkpoint(state)
    return Found(search.name, search.box, state)


def search(problem: Problem, settings: Settings, budget: Budget, dtype, progress: Progress | None = None) -> Found:
    """``run(make(problem, settings, dtype), budget)``: one whole search."""
    return run(make(problem, settings, dtype), budget, progress=progress)
