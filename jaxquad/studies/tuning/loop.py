"""``tune``: gradient descent on the objective over the training samples, validated on held-out ones.

Each iteration takes the gradient at the current parameters (with φ annealed, ``phi_schedule``),
lets the safeguard take the last step back (``safeguard``), steps the optimiser, and every
``Settings.validate_every`` iterations scores the new parameters on the validation samples with the
flown law; the best validated iterate is kept next to the last one. A CheckpointStore, when given,
keeps the loop's state every ``Settings.checkpoint_every`` iterations, and a resumed run ends with
the same gains as an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.flatten_util import ravel_pytree

from jaxquad.controllers import gains as gain_paths
from jaxquad.studies import statistics
from jaxquad.studies.tuning.bounds import to_gains, to_unconstrained
from jaxquad.studies.tuning.checkpoint import Checkpoint, CheckpointStore, LoopState
from jaxquad.studies.tuning.gradient import make_gradient
from jaxquad.studies.tuning.objective import make_loss
from jaxquad.studies.tuning.optimizer import Settings, StepPoint, make_optimizer, phi_schedule, safeguard
from jaxquad.studies.tuning.problem import Problem, check

__all__ = ["Iterate", "TuningResult", "mean_metrics", "tune"]


class Iterate(NamedTuple):
    """One iterate: after ``iteration`` iterations, the unconstrained ``params`` and the gains pytree."""

    iteration: int
    params: dict
    gains: Any


class TuningResult(NamedTuple):
    """What ``tune`` returns: the ``final`` Iterate, the ``best`` validated one (the final one
    without validation) and the ``history``, one record (a dict) per iteration: ``iteration``,
    ``loss`` and ``diverged`` (training samples) at its start, ``phi``, ``rejected`` when the
    safeguard took the last step back, ``grad_norm``, ``step_scale``, ``gains`` by name after its
    step, ``seconds`` since the start, and ``validation`` (the loss and ``mean_metrics``) where validated."""

    final: Iterate
    best: Iterate
    history: list


# The metrics a tuning run reports, as means over the non-diverged samples.
REPORTED_MEANS = ("pos_rms", "pos_rms_window", "att_rms_deg", "att_rms_window_deg", "thrust_rms", "torque_rms")


def mean_metrics(metrics) -> dict:
    """``statistics.nondiverged_means`` of ``REPORTED_MEANS``, and the diverged count."""
    return statistics.nondiverged_means(metrics, REPORTED_MEANS)


class _Compiled(NamedTuple):
    """The jitted pieces of a run: ``value_and_grad`` of the training loss, ``evaluate`` the
    validation loss (None without validation) and ``apply`` one scaled optimiser step."""

    value_and_grad: Callable
    evaluate: Callable | None
    apply: Callable


def _compile(problem: Problem, settings: Settings, params, optimizer) -> _Compiled:
    quiet = dataclasses.replace(problem.config, log_every=0)
    loss = make_loss(problem.controller, quiet, problem.bounds, problem.objective, problem.reference)
    evaluate = None
    if problem.validation is not None:
        flown = dataclasses.replace(problem.validation_config or problem.config, log_every=0)
        controller = problem.validation_controller or problem.controller
        evaluate = jax.jit(make_loss(controller, flown, problem.bounds, problem.objective, problem.reference))

    @jax.jit
    def apply(grads, opt_state, params, scale):
        # optax's Adam bias correction raises a Python float to an int32 count, which strict
        # dtype promotion refuses; the promotion it needs is the standard one.
        with jax.numpy_dtype_promotion("standard"):
            updates, opt_state = optimizer.update(grads, opt_state, params)
            return optax.apply_updates(params, jax.tree.map(lambda u: scale * u, updates)), opt_state

    return _Compiled(jax.jit(make_gradient(loss, params, settings.gradient)), evaluate, apply)


def _initial_state(params, optimizer) -> LoopState:
    dtype = jax.tree.leaves(params)[0].dtype
    opt_state = optimizer.init(params)
    start = StepPoint(
        params,
        opt_state,
        jax.tree.map(jnp.zeros_like, params),
        jnp.asarray(math.inf, dtype),
        jnp.asarray(np.iinfo(np.int32).max, jnp.int32),
    )
    return LoopState(params, opt_state, params, start, jnp.asarray(1.0, dtype))


def _training_gains(problem: Problem, settings: Settings, iteration: int, dtype):
    """``(φ, gains)`` of the training runs at ``iteration``: the base gains with φ annealed (``phi_schedule``)."""
    if problem.width is None:
        return None, problem.gains
    phi = phi_schedule(settings, float(gain_paths.get(problem.gains, problem.width)), iteration)
    return phi, gain_paths.replace(problem.gains, problem.width, jnp.asarray(phi, dtype))


def _train_step(problem: Problem, settings: Settings, compiled: _Compiled, state: LoopState, iteration: int):
    """One gradient step from ``state``: ``(state, record)`` (TuningResult's record, without ``seconds``)."""
    phi, gains = _training_gains(problem, settings, iteration, jax.tree.leaves(state.params)[0].dtype)
    (value, metrics), grads = compiled.value_and_grad(state.params, gains, problem.train.plants, problem.train.x0s)
    diverged = jnp.sum(metrics.diverged.astype(jnp.int32))
    record = {"iteration": iteration + 1, "loss": float(value), "diverged": int(diverged), "phi": phi}
    reached = StepPoint(state.params, state.opt_state, grads, value, diverged)
    start, scale, rejected = safeguard(state.start, reached, state.scale, settings.safeguard)
    if rejected:
        record["rejected"] = True
    params, opt_state = compiled.apply(start.grads, start.opt_state, start.params, scale)
    flat_grads = ravel_pytree(start.grads)[0]
    tuned = to_gains(params, problem.gains, problem.bounds)
    record.update(
        {
            "grad_norm": float(jnp.sqrt(flat_grads @ flat_grads)),
            "step_scale": float(scale),
            "gains": {b.name: np.asarray(gain_paths.get(tuned, b.path)).tolist() for b in problem.bounds},
        }
    )
    return state._replace(params=params, opt_state=opt_state, start=start, scale=scale), record


def _validate(problem: Problem, compiled: _Compiled, state: LoopState, history: list):
    """``(best params, validation record)`` after scoring ``state.params`` on the validation samples."""
    assert compiled.evaluate is not None and problem.validation is not None  # called only with validation
    validation = problem.validation
    value, metrics = compiled.evaluate(state.params, problem.gains, validation.plants, validation.x0s)
    value = float(value)
    losses = [r["validation"]["loss"] for r in history if "validation" in r]
    best = state.params if value < min(losses, default=math.inf) else state.best
    return best, {"loss": value, **mean_metrics(metrics)}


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
    optimizer = make_optimizer(settings)
    params = to_unconstrained(problem.gains, problem.bounds)
    compiled = _compile(problem, settings, params, optimizer)
    state, start, history = _initial_state(params, optimizer), 0, []
    saved = checkpoints.load(state) if resume and checkpoints is not None else None
    if saved is not None:
        start, state, history = saved.iteration, saved.state, list(saved.history)
    tic = time.perf_counter()
    for iteration in range(start, settings.iterations):
        state, record = _train_step(problem, settings, compiled, state, iteration)
        record["seconds"] = time.perf_counter() - tic
        if compiled.evaluate is None:
            state = state._replace(best=state.params)
        elif _due(iteration, settings.validate_every, settings):
            best, record["validation"] = _validate(problem, compiled, state, history)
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
    gains = lambda params: to_gains(params, problem.gains, problem.bounds)
    return TuningResult(
        final=Iterate(history[-1]["iteration"], state.params, gains(state.params)),
        best=Iterate(best_iteration, state.best, gains(state.best)),
        history=history,
    )
