"""``tune``: minimise the objective over the training samples by ``Settings.method``, validated on
held-out ones.

The loop is the same for every method (``method.Method``): each iteration anneals φ
(``phi_schedule``) and lets the method step its K iterates; every ``Settings.validate_every``
iterations the iterates are scored on the validation samples with the flown law, in one batched
call, and the best validated one so far is kept. A CheckpointStore, when given, keeps the loop's
state every ``Settings.checkpoint_every`` iterations, and a resumed run ends with the same gains,
bit for bit, as an uninterrupted one.

Methods (``optimizer.METHODS``): ``adam`` (``descent``), ``line_search`` and ``lbfgs``
(``line_search``), ``cmaes`` and ``random`` (``population``), ``hybrid`` (``hybrid``).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from jaxquad.controllers import gains as gain_paths
from jaxquad.studies import statistics
from jaxquad.studies.tuning.bounds import to_gains, to_unconstrained
from jaxquad.studies.tuning.candidates import many, validation_loss
from jaxquad.studies.tuning.checkpoint import Checkpoint, CheckpointStore, LoopState
from jaxquad.studies.tuning.descent import adam
from jaxquad.studies.tuning.hybrid import hybrid
from jaxquad.studies.tuning.line_search import line_search
from jaxquad.studies.tuning.method import Method
from jaxquad.studies.tuning.optimizer import Settings, phi_schedule
from jaxquad.studies.tuning.population import population
from jaxquad.studies.tuning.problem import Problem, check

__all__ = ["Iterate", "TuningResult", "make_method", "mean_metrics", "tune"]


class Iterate(NamedTuple):
    """One iterate: after ``iteration`` iterations, the unconstrained ``params`` and the gains pytree."""

    iteration: int
    params: dict
    gains: Any


class TuningResult(NamedTuple):
    """What ``tune`` returns: the ``final`` Iterate (of the start with the lowest last training
    loss), the ``best`` validated one (the final one without validation) and the ``history``, one
    record (a dict) per iteration: ``method.Method``'s record (``loss``, ``start``, ``diverged``,
    ``gradient``, and a method's own fields: ``grad_norm``, ``step_scale``, ``rejected`` when
    the safeguard took the last step back, ``best_so_far``, ``losses`` of every start), and
    ``iteration``, ``phi``, ``gains`` by name after its step (of the record's start), ``seconds``
    since the start, and ``validation`` (the loss, ``start``, ``mean_metrics`` and ``diverge_time``,
    the earliest divergence time [s] of a validation sample, None when none diverged) where validated."""

    final: Iterate
    best: Iterate
    history: list


# The metrics a tuning run reports, as means over the non-diverged samples.
REPORTED_MEANS = (
    "pos_rms",
    "pos_rms_window",
    "att_rms_deg",
    "att_rms_window_deg",
    "thrust_rms",
    "torque_rms",
    "rate_peak",
)


def mean_metrics(metrics) -> dict:
    """``statistics.nondiverged_means`` of ``REPORTED_MEANS``, and the diverged count."""
    return statistics.nondiverged_means(metrics, REPORTED_MEANS)


def make_method(problem: Problem, settings: Settings, u0, unravel, time_limit: float | None = None) -> Method:
    """The Method of ``settings.method`` (``method`` module) from the flat start u0 (n,)."""
    if settings.method == "adam":
        return adam(problem, settings, u0, unravel)
    if settings.method in ("line_search", "lbfgs"):
        return line_search(problem, settings, u0, unravel, lbfgs=settings.method == "lbfgs")
    if settings.method == "hybrid":
        return hybrid(problem, settings, u0, unravel, time_limit)
    return population(problem, settings, u0, unravel, settings.method)


def _training_gains(problem: Problem, settings: Settings, iteration: int, dtype):
    """``(φ, gains)`` of the training runs at ``iteration``: the base gains with φ annealed (``phi_schedule``)."""
    if problem.width is None:
        return None, problem.gains
    phi = phi_schedule(settings, float(gain_paths.get(problem.gains, problem.width)), iteration)
    return phi, gain_paths.replace(problem.gains, problem.width, jnp.asarray(phi, dtype))


def _validate(problem: Problem, evaluate: Callable, state: LoopState, history: list):
    """``(best (n,), validation record)`` after scoring every start of ``state.params`` on the
    validation samples in one call; the record is the best start's: its loss, ``start``,
    ``mean_metrics`` and ``diverge_time``, the earliest divergence time [s] of its diverged
    samples (None when none diverged)."""
    assert problem.validation is not None  # called only with validation
    values, metrics = evaluate(state.params, problem.gains, problem.validation.plants, problem.validation.x0s)
    values = np.asarray(values, np.float64)
    k = int(np.argmin(np.where(np.isnan(values), np.inf, values)))
    losses = [r["validation"]["loss"] for r in history if "validation" in r]
    best = state.params[k] if values[k] < min(losses, default=math.inf) else state.best
    chosen = jax.tree.map(lambda leaf: leaf[k], metrics)
    diverged = np.asarray(chosen.diverged, bool)
    first = float(np.min(np.asarray(chosen.diverge_time)[diverged])) if diverged.any() else None
    return best, {"loss": float(values[k]), "start": k, **mean_metrics(chosen), "diverge_time": first}


def _due(iteration: int, every: int, settings: Settings) -> bool:
    """Whether the 0-based ``iteration`` is one of every ``every``-th, or the last."""
    return (iteration + 1) % every == 0 or iteration + 1 == settings.iterations


def tune(
    problem: Problem,
    settings: Settings = Settings(),
    *,
    checkpoints: CheckpointStore | None = None,
    resume: bool = False,
    progress: Callable | None = None,
    time_limit: float | None = None,
) -> TuningResult:
    """Minimise ``problem.objective`` over ``problem.train`` (module docstring); validate on ``problem.validation``.

    Args:
        problem: Problem; settings: Settings. Both are checked before anything is compiled (TuneError).
        checkpoints: CheckpointStore of the loop's state (None keeps nothing).
        resume: continue from the checkpoint ``checkpoints`` holds, when it holds one.
        progress: called as ``progress(record)`` after each iteration (TuningResult's record).
        time_limit: stop after the first iteration that ends more than this many seconds after the
            start (compilation included); None runs every iteration.
    """
    check(problem, settings)
    u0, unravel = ravel_pytree(to_unconstrained(problem.gains, problem.bounds))
    method = make_method(problem, settings, u0, unravel, time_limit)
    evaluate = None if problem.validation is None else jax.jit(many(validation_loss(problem), unravel))
    params, method_state = method.start()
    state, start, history = LoopState(params, u0, method_state), 0, []
    saved = checkpoints.load(state) if resume and checkpoints is not None else None
    if saved is not None:
        start, state, history = saved.iteration, saved.state, list(saved.history)
    tic = time.perf_counter()
    for iteration in range(start, settings.iterations):
        phi, gains = _training_gains(problem, settings, iteration, u0.dtype)
        params, method_state, record = method.step(
            state.params, state.method, iteration, gains, time.perf_counter() - tic
        )
        state = state._replace(params=params, method=method_state)
        tuned = to_gains(unravel(params[record["start"]]), problem.gains, problem.bounds)
        record = {"iteration": iteration + 1, **record, "phi": phi}
        record["gains"] = {b.name: np.asarray(gain_paths.get(tuned, b.path)).tolist() for b in problem.bounds}
        record["seconds"] = time.perf_counter() - tic
        if evaluate is None:
            state = state._replace(best=params[record["start"]])
        elif _due(iteration, settings.validate_every, settings):
            best, record["validation"] = _validate(problem, evaluate, state, history)
            state = state._replace(best=best)
        history.append(record)
        if checkpoints is not None and _due(iteration, settings.checkpoint_every, settings):
            checkpoints.save(Checkpoint(iteration + 1, state, list(history)))
        if progress is not None:
            progress(record)
        if time_limit is not None and record["seconds"] > time_limit:
            break
    validated = [r for r in history if "validation" in r]
    best_iteration = (min(validated, key=lambda r: r["validation"]["loss"]) if validated else history[-1])["iteration"]
    final = state.params[history[-1]["start"]]
    iterate = lambda iteration, u: Iterate(iteration, unravel(u), to_gains(unravel(u), problem.gains, problem.bounds))
    return TuningResult(
        final=iterate(history[-1]["iteration"], final), best=iterate(best_iteration, state.best), history=history
    )
