"""``tune.method = "adam"``: clipped Adam steps on the gradient over every training sample.

Each iteration takes the gradient at each start's iterate (the K starts batched), lets the
safeguard take the last step back (``optimizer.safeguard``) and steps the optimiser
(``optimizer.make_optimizer``): u ← u + c · Adam(clip(∇L(u))), c the safeguard's step scale.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad.studies.tuning.candidates import gradient_of_starts, starting_points
from jaxquad.studies.tuning.method import Method, best_start
from jaxquad.studies.tuning.optimizer import Settings, StepPoint, make_optimizer, safeguard
from jaxquad.studies.tuning.problem import Problem

__all__ = ["AdamState", "adam"]


class AdamState(NamedTuple):
    """Adam's state of K starts (every leaf with a leading (K,) axis): ``opt_state`` after the last
    step, ``start`` the StepPoint where the last step started, ``scale`` (K,) the step scales."""

    opt_state: Any
    start: StepPoint
    scale: Any


def adam(problem: Problem, settings: Settings, u0, unravel) -> Method:
    """The Method of clipped Adam on a cosine schedule (module docstring)."""
    optimizer = make_optimizer(settings)
    value_and_grad = jax.jit(gradient_of_starts(problem, unravel, u0, settings.gradient))

    @jax.jit
    def apply(grads, opt_state, params, scale):
        # optax's Adam bias correction raises a Python float to an int32 count, which strict
        # dtype promotion refuses; the promotion it needs is the standard one.
        def one(g, state, u, c):
            with jax.numpy_dtype_promotion("standard"):
                updates, state = optimizer.update(g, state, u)
                return u + c * updates, state

        return jax.vmap(one)(grads, opt_state, params, scale)

    def start():
        params = starting_points(u0, settings)
        k = params.shape[0]
        opt_state = jax.vmap(optimizer.init)(params)
        point = StepPoint(
            params,
            opt_state,
            jnp.zeros_like(params),
            jnp.full((k,), math.inf, params.dtype),
            jnp.full((k,), np.iinfo(np.int32).max, jnp.int32),
        )
        return params, AdamState(opt_state, point, jnp.ones((k,), params.dtype))

    def step(params, state: AdamState, iteration, base_gains, seconds):
        (value, metrics), grads = value_and_grad(params, base_gains, problem.train.plants, problem.train.x0s)
        diverged = jnp.sum(metrics.diverged, axis=-1, dtype=jnp.int32)
        reached = StepPoint(params, state.opt_state, grads, value, diverged)
        start, scale, rejected = safeguard(state.start, reached, state.scale, settings.safeguard)
        params, opt_state = apply(start.grads, start.opt_state, start.params, scale)
        record = best_start(value, diverged) | {"gradient": True}
        k = record["start"]
        if bool(rejected[k]):
            record["rejected"] = True
        record["grad_norm"] = float(jnp.linalg.norm(start.grads[k]))
        record["step_scale"] = float(scale[k])
        return params, AdamState(opt_state, start, scale), record

    return Method(start, step)
