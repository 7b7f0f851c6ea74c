"""Exact feed-forward: the first two time derivatives of a command along a nominal vector field.

A cascade's outer loop makes a command ``c(y, t)`` (a desired attitude, desired Euler angles)
from the controller's view ``y`` of the state. Its derivatives along the nominal closed loop
``ẏ = f(y, t)`` are nested forward-mode derivatives (equations.md section 3, D27):

    ċ = ∂c/∂y f + ∂c/∂t = jvp(c, (y, t), (f(y, t), 1))
    c̈ = jvp(ċ, (y, t), (f(y, t), 1))

No command filter and no finite differences. For a desired attitude Q_d (a Quaternion),

    ω_d = 2 vec(Q_d* ⊗ Q̇_d),   ω̇_d = 2 vec(Q_d* ⊗ Q̈_d)

(the term Q̇_d* ⊗ Q̇_d = ‖Q̇_d‖² has no vector part).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxquad.math import quaternion as quat

__all__ = ["along", "body_rates"]


def along(command, field, y, t):
    """``(c, ċ, c̈, aux)`` of ``command(y, t) -> (c, aux)`` along ``ẏ = field(y, t)`` (module docstring).

    Args:
        command: pure function ``(y, t) -> (c, aux)``; ``c`` and ``aux`` any pytrees.
        field: pure function ``(y, t) -> ẏ``, a pytree shaped like ``y``.
        y: the pytree of states the command depends on.
        t: () time [s].
    """
    one = jnp.ones_like(t)

    def first(y, t):
        (c, aux), (c_dot, _) = jax.jvp(command, (y, t), (field(y, t), one))
        return c_dot, (c, aux)  # c rides as aux: the outer jvp differentiates ċ only

    c_dot, c_ddot, (c, aux) = jax.jvp(first, (y, t), (field(y, t), one), has_aux=True)
    return c, c_dot, c_ddot, aux


def body_rates(q_des, q_des_dot, q_des_ddot):
    """``(ω_d, ω̇_d)``: Vector3s in the desired body frame [rad/s], [rad/s²] (module docstring)."""
    conj = quat.conjugate(q_des)
    return 2.0 * quat.multiply(conj, q_des_dot).vector, 2.0 * quat.multiply(conj, q_des_ddot).vector
