"""Fixed-step explicit integrators on pytree states.

A vector field is ``field(y, t) -> (ẏ, aux)`` where ``aux`` is whatever the field computed that a
caller wants to log; every method returns ``(y_next, aux)`` with ``aux`` from its first stage, i.e.
the values at the start of the step.

* ``euler``: ``y⁺ = y + h k1``, order 1.
* ``rk4``: the classical Runge–Kutta method, ``y⁺ = y + h/6 (k1 + 2k2 + 2k3 + k4)``, order 4.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

__all__ = ["INTEGRATORS", "euler_step", "rk4_step"]


def _axpy(y, h, k):
    return jax.tree.map(lambda a, b: a + h * b, y, k)


def euler_step(field, y, t, dt):
    """One forward-Euler step of size ``dt`` [s] from ``(y, t)``."""
    k1, aux = field(y, t)
    return _axpy(y, dt, k1), aux


def rk4_step(field, y, t, dt):
    """One classical RK4 step of size ``dt`` [s] from ``(y, t)``; the field is evaluated 4 times.

    Returns ``(y⁺, aux)``: ``y⁺ = y + dt/6 (k1 + 2k2 + 2k3 + k4)``, a pytree like ``y``, and the
    first stage's ``aux`` (the field's at ``(y, t)``).

    The four stages run as a ``lax.scan`` over their Butcher coefficients (nodes ``0, ½, ½, 1``,
    weights ``1, 2, 2, 1``; stage i starts from ``y + c_i dt k_(i−1)``), so the field, which
    dominates the cost, is compiled once rather than four times. The first stage's ``aux`` rides in
    the loop's carry (each later stage keeps it by a select) rather than leaving the loop stacked
    four times: a [4, batch] stack is larger than the 512 bytes under which XLA:CPU runs a loop
    body's kernels in order rather than through its thread pool.

    The field is ``jax.checkpoint``-ed, so that reverse mode keeps only each stage's input and
    recomputes the field's linearisation in the transposed stage loop, instead of stacking the
    residuals of every operation of the field over the four stages and reading them back by dynamic
    slices. A forward evaluation, or a jvp, computes the same values as without the checkpoint.
    ``prevent_cse=False``: the scan already keeps the recomputation apart (JAX's advice for a
    checkpoint inside a scan), and the barrier that would otherwise guard it would hold forward mode's
    fusions apart too. What each choice costs and saves: ``docs/performance.md``.
    """
    field = jax.checkpoint(field, prevent_cse=False)
    dtype = jax.tree.leaves(y)[0].dtype
    nodes = jnp.asarray([0.0, 0.5, 0.5, 1.0], dtype) * dt
    weights = jnp.asarray([1.0, 2.0, 2.0, 1.0], dtype)
    first = jnp.asarray([True, False, False, False])

    def stage(carry, coefficients):
        k, total, kept = carry
        offset, weight, is_first = coefficients
        k_next, aux = field(_axpy(y, offset, k), t + offset)
        kept = jax.tree.map(lambda new, old: jnp.where(is_first, new, old), aux, kept)
        return (k_next, _axpy(total, weight, k_next), kept), None

    zeros = jax.tree.map(jnp.zeros_like, y)
    no_aux = jax.tree.map(lambda a: jnp.zeros(a.shape, a.dtype), jax.eval_shape(field, y, t)[1])
    (_, total, aux), _ = jax.lax.scan(stage, (zeros, zeros, no_aux), (nodes, weights, first))
    return _axpy(y, dt / 6.0, total), aux


INTEGRATORS = {"euler": euler_step, "rk4": rk4_step}
