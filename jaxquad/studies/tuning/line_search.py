"""``tune.method = "line_search"`` and ``"lbfgs"``: a descent direction from a gradient, then a line
search whose step sizes are all scored on the full training batch in one batched call.

At iterate u (one per start) with step scale s, an iteration

1. takes the gradient g = ∇L_S(u) over a few samples S (``Settings.gradient_samples``, the block
   ``candidates.rotation`` of the batch at this iteration; ``lbfgs``: every sample, so that the
   curvature pairs see one loss);
2. turns it into a direction: d = −g/‖g‖ (``line_search``), or d = −H g with H optax's L-BFGS
   inverse-Hessian estimate (``scale_by_lbfgs``, its memory of the past steps and gradients);
3. scores u + α_j d for the C + 1 steps α_j = s f_j, f = (0, 2^(−⌊(C−1)/2⌋), …, 2^(C−1−⌊(C−1)/2⌋))
   (C = ``Settings.candidates``), on every training sample, all starts and steps in one call
   (vmap over the K (C + 1) candidates and the N samples);
4. moves to the best candidate, u ← u + α_j* d, and sets s ← α_j*, or s ← s f_1 when the step of 0
   is the best (the iterate stays; the next gradient, from other samples, differs).

The first s is ``Settings.learning_rate``. The loss never rises on the training batch: the step of 0
is always a candidate.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from jaxquad.studies.tuning.candidates import (
    descent_direction,
    gradient_of_starts,
    many,
    rotation,
    starting_points,
    subset,
    training_loss,
)
from jaxquad.studies.tuning.method import Method, best_start
from jaxquad.studies.tuning.optimizer import Settings
from jaxquad.studies.tuning.problem import Batch, Problem

__all__ = ["SearchState", "line_search", "step_factors"]


class SearchState(NamedTuple):
    """The line search's state of K starts: ``scale`` (K,) the step scales s and ``memory`` the
    L-BFGS state (each leaf with a leading (K,) axis; ``()`` for ``line_search``)."""

    scale: Any
    memory: Any


def step_factors(candidates: int, dtype):
    """f (C + 1,): 0, then C powers of two from 2^(−⌊(C−1)/2⌋) up (module docstring)."""
    powers = jnp.arange(candidates) - (candidates - 1) // 2
    return jnp.concatenate([jnp.zeros((1,), dtype), jnp.exp2(powers.astype(dtype))])


def line_search(problem: Problem, settings: Settings, u0, unravel, lbfgs: bool = False) -> Method:
    """The Method of a direction (−g/‖g‖, or L-BFGS's with ``lbfgs``) and the batched line search."""
    value_and_grad = gradient_of_starts(problem, unravel, u0, settings.gradient)
    score = many(training_loss(problem), unravel)
    memory = optax.scale_by_lbfgs() if lbfgs else None
    total = jax.tree.leaves(problem.train)[0].shape[0]
    size = total if lbfgs or settings.gradient_samples is None else min(settings.gradient_samples, total)
    factors = step_factors(settings.candidates, u0.dtype)

    def direction(grads, state, params):
        if memory is None:
            return descent_direction(grads), state
        precondition = lambda g, s, u: memory.update(g, s, u)
        with jax.numpy_dtype_promotion("standard"):  # optax's L-BFGS mixes int32 counts and floats
            updates, state = jax.vmap(precondition)(grads, state, params)
        return -updates, state

    @jax.jit
    def search(params, state: SearchState, base_gains, indices, train: Batch):
        sampled = subset(train, indices)
        (_, _), grads = value_and_grad(params, base_gains, sampled.plants, sampled.x0s)
        d, memory_state = direction(grads, state.memory, params)
        steps = state.scale[:, None] * factors[None, :]  # (K, C + 1)
        points = params[:, None, :] + steps[..., None] * d[:, None, :]  # (K, C + 1, n)
        k, c, n = points.shape
        values, metrics = score(points.reshape(k * c, n), base_gains, train.plants, train.x0s)
        values = values.reshape(k, c)
        best = jnp.argmin(jnp.where(jnp.isnan(values), jnp.inf, values), axis=1)  # (K,)
        chosen = jnp.take_along_axis(steps, best[:, None], axis=1)[:, 0]
        scale = jnp.where(best > 0, chosen, state.scale * factors[1])
        params = jnp.take_along_axis(points, best[:, None, None], axis=1)[:, 0]
        diverged = jnp.sum(metrics.diverged.reshape(k, c, -1)[:, 0], axis=-1, dtype=jnp.int32)
        return params, SearchState(scale, memory_state), values[:, 0], diverged, jnp.linalg.norm(grads, axis=-1)

    def start():
        params = starting_points(u0, settings)
        k = params.shape[0]
        state = () if memory is None else jax.vmap(memory.init)(params)
        return params, SearchState(jnp.full((k,), settings.learning_rate, u0.dtype), state)

    def step(params, state: SearchState, iteration, base_gains, seconds):
        indices = rotation(iteration, size, total)
        params, state, value, diverged, grad_norm = search(params, state, base_gains, indices, problem.train)
        record = best_start(value, diverged) | {"gradient": True}
        record["grad_norm"] = float(grad_norm[record["start"]])
        record["step_scale"] = float(state.scale[record["start"]])
        return params, state, record

    return Method(start, step)
