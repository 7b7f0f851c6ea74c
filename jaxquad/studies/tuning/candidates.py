"""What a tuning method evaluates: the training and validation losses at flat parameter vectors,
many of them in one batched call, their gradients at several starts, and subsets of a batch.

Every tuning method works on flat unconstrained vectors u (n,) (``jax.flatten_util.ravel_pytree``
of ``bounds.to_unconstrained``). ``many`` turns a ``make_loss`` loss into the loss of P candidates
U (P, n) over the same samples, vmapped over the candidates (and, inside the loss, the samples), so
that a population, a line search's step sizes or a set of starting points is one call.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad.studies.tuning.gradient import make_gradient, resolved_mode
from jaxquad.studies.tuning.objective import make_loss
from jaxquad.studies.tuning.optimizer import Settings
from jaxquad.studies.tuning.problem import Batch, Problem

__all__ = [
    "descent_direction",
    "flat_loss",
    "gradient_of_starts",
    "many",
    "rotation",
    "starting_points",
    "subset",
    "training_loss",
    "validation_loss",
]


def flat_loss(loss: Callable, unravel: Callable) -> Callable:
    """``loss(u (n,), base_gains, plants, x0s)`` of a ``make_loss`` loss, at the flat vector u."""
    return lambda u, base_gains, plants, x0s: loss(unravel(u), base_gains, plants, x0s)


def descent_direction(grads):
    """``−g/‖g‖`` along the last axis of ``grads`` (n,) or (K, n); 0 where g = 0."""
    norm = jnp.linalg.norm(grads, axis=-1, keepdims=True)
    return -grads / jnp.where(norm > 0, norm, 1)


def many(loss: Callable, unravel: Callable) -> Callable:
    """``f(U (P, n), base_gains, plants, x0s) -> (costs (P,), Metrics with leading (P, N) axes)``:
    ``make_loss``'s loss of each row of U over the N samples, in one batched call (not jitted)."""
    return jax.vmap(flat_loss(loss, unravel), in_axes=(0, None, None, None))


def rotation(iteration: int, size: int, total: int):
    """Indices (size,) of the ``iteration``-th block of ``size`` samples of ``total``, cyclically:
    (iteration · size + j) mod total, j = 0 … size − 1; every sample once per ⌈total/size⌉ blocks."""
    return (iteration * size + jnp.arange(size)) % total


def subset(batch: Batch, indices) -> Batch:
    """The samples ``indices`` (m,) of ``batch``."""
    return jax.tree.map(lambda leaf: jnp.take(leaf, indices, axis=0), batch)


def training_loss(problem: Problem, gains_per_sample: bool = False) -> Callable:
    """The ``make_loss`` loss of the training runs (their SimConfig with ``log_every = 0``)."""
    quiet = dataclasses.replace(problem.config, log_every=0)
    return make_loss(problem.controller, quiet, problem.bounds, problem.objective, problem.reference, gains_per_sample)


def validation_loss(problem: Problem) -> Callable:
    """The ``make_loss`` loss of the validation runs: the flown law and SimConfig (those of training
    when the problem gives none)."""
    flown = dataclasses.replace(problem.validation_config or problem.config, log_every=0)
    controller = problem.validation_controller or problem.controller
    return make_loss(controller, flown, problem.bounds, problem.objective, problem.reference)


def gradient_of_starts(problem: Problem, unravel: Callable, u0, mode: str) -> Callable:
    """``value_and_grad(U (K, n), base_gains, plants, x0s) -> ((costs (K,), Metrics (K, N, ...)),
    grads (K, n))``: ``gradient.make_gradient`` of the training loss in ``mode`` at each of K starts,
    batched (not jitted)."""
    mode = resolved_mode(mode, u0.shape[0])
    loss = flat_loss(training_loss(problem, gains_per_sample=mode == "reverse"), unravel)
    return jax.vmap(make_gradient(loss, u0, mode), in_axes=(0, None, None, None))


def starting_points(u0, settings: Settings):
    """U (K, n), K = ``settings.starts``: u0, then u0 + σ z_k with z_k ~ N(0, I) drawn from
    ``numpy.random.default_rng(settings.seed)`` (σ = ``settings.sigma``)."""
    draws = np.random.default_rng(settings.seed).standard_normal((settings.starts - 1, u0.shape[0]))
    spread = np.asarray(u0, np.float64) + settings.sigma * draws
    return jnp.concatenate([u0[None], jnp.asarray(spread, u0.dtype)])
