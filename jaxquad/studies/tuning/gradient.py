"""The gradient of the loss with respect to the unconstrained parameters, in reverse or forward mode.

Reverse mode is ``jax.value_and_grad`` through the checkpointed scan (every step's carry is kept
up to ``sim.time_loop.STORED_CARRIES_BYTES`` per sample, one carry per chunk beyond); forward mode
is one ``jax.jvp`` per tuned component, vmapped (as DiffTune does); ``"auto"`` takes forward mode
for at most ``FORWARD_MAX`` components.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jax.flatten_util import ravel_pytree

__all__ = ["FORWARD_MAX", "make_gradient", "resolved_mode"]

# ``"auto"`` takes forward mode (one jvp per component) up to this many tuned components, reverse mode
# (one backward pass) above; the timings that set it: docs/performance.md
FORWARD_MAX = 16


def resolved_mode(mode: str, size: int) -> str:
    """``"reverse"`` or ``"forward"``: ``mode`` with ``"auto"`` resolved for ``size`` tuned components."""
    if mode == "auto":
        return "forward" if size <= FORWARD_MAX else "reverse"
    return mode


def make_gradient(loss, params, mode: str):
    """``value_and_grad(params, base_gains, plants, x0s) -> ((cost, metrics), grads)`` of a
    ``make_loss`` loss in ``mode`` (``"auto"``, ``"reverse"`` or ``"forward"``); ``params`` gives the
    parameters' structure. Reverse mode runs faster on a loss made with ``gains_per_sample``, forward
    mode on one made without (``make_loss``)."""
    mode = resolved_mode(mode, sum(leaf.size for leaf in jax.tree.leaves(params)))
    if mode == "reverse":
        return jax.value_and_grad(loss, has_aux=True)

    _, unflatten = ravel_pytree(params)

    def value_and_grad(params, base_gains, plants, x0s):
        flat, _ = ravel_pytree(params)
        scalar = lambda v: loss(unflatten(v), base_gains, plants, x0s)
        directional = lambda e: jax.jvp(scalar, (flat,), (e,), has_aux=True)
        value, slopes, metrics = jax.vmap(directional, out_axes=(None, 0, None))(
            jnp.eye(flat.shape[0], dtype=flat.dtype)
        )
        return (value, metrics), unflatten(slopes)

    return value_and_grad
