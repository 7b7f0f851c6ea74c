"""Fixed-step explicit integrators on pytree states.

A vector field is ``field(y, t) -> (ẏ, aux)`` where ``aux`` is whatever the field computed that a
caller wants to log; every method returns ``(y_next, aux)`` with ``aux`` from its first stage, i.e.
the values at the start of the step.

* ``euler``: ``y⁺ = y + h k1``, order 1.
* ``rk4``: the classical Runge–Kutta method, ``y⁺ = y + h/6 (k1 + 2k2 + 2k3 + k4)``, order 4.
"""

from __future__ import annotations

import jax

__all__ = ["euler_step", "rk4_step", "INTEGRATORS"]


def _axpy(y, h, k):
    return jax.tree.map(lambda a, b: a + h * b, y, k)


def euler_step(field, y, t, dt):
    """One forward-Euler step of size ``dt`` [s] from ``(y, t)``."""
    k1, aux = field(y, t)
    return _axpy(y, dt, k1), aux


def rk4_step(field, y, t, dt):
    """One classical RK4 step of size ``dt`` [s] from ``(y, t)``; the field is evaluated 4 times."""
    k1, aux = field(y, t)
    k2, _ = field(_axpy(y, 0.5 * dt, k1), t + 0.5 * dt)
    k3, _ = field(_axpy(y, 0.5 * dt, k2), t + 0.5 * dt)
    k4, _ = field(_axpy(y, dt, k3), t + dt)
    increment = jax.tree.map(lambda a, b, c, d: (a + 2.0 * (b + c) + d) / 6.0, k1, k2, k3, k4)
    return _axpy(y, dt, increment), aux


INTEGRATORS = {"euler": euler_step, "rk4": rk4_step}
