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

    The four stages run as a ``lax.scan`` over their Butcher coefficients (nodes ``0, ½, ½, 1``,
    weights ``1, 2, 2, 1``; stage i starts from ``y + c_i dt k_(i−1)``), so the field, which
    dominates the cost, is compiled once rather than four times.
    """
    dtype = jax.tree.leaves(y)[0].dtype
    nodes = jnp.asarray([0.0, 0.5, 0.5, 1.0], dtype) * dt
    weights = jnp.asarray([1.0, 2.0, 2.0, 1.0], dtype)

    def stage(carry, coefficients):
        k, total = carry
        offset, weight = coefficients
        k_next, aux = field(_axpy(y, offset, k), t + offset)
        return (k_next, _axpy(total, weight, k_next)), aux

    zeros = jax.tree.map(jnp.zeros_like, y)
    (_, total), aux = jax.lax.scan(stage, (zeros, zeros), (nodes, weights))
    return _axpy(y, dt / 6.0, total), jax.tree.map(lambda a: a[0], aux)


INTEGRATORS = {"euler": euler_step, "rk4": rk4_step}
