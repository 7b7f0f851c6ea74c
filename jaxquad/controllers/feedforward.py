"""Exact feed-forward: the first two time derivatives of a command along a nominal vector field.

A cascade's outer loop makes a command ``c(y, t)`` (a desired attitude, desired Euler angles)
from the controller's view ``y`` of the state. Its derivatives along the nominal closed loop
``ẏ = f(y, t)`` are nested forward-mode derivatives (docs/equations.md, "Desired rates", D27):

    ċ = ∂c/∂y f + ∂c/∂t = jvp(c, (y, t), (f(y, t), 1))
    c̈ = jvp(ċ, (y, t), (f(y, t), 1))

No command filter and no finite differences. For a desired attitude Q_d (a Quaternion),

    ω_d = 2 vec(Q_d* ⊗ Q̇_d),   ω̇_d = 2 vec(Q_d* ⊗ Q̈_d)

(the term Q̇_d* ⊗ Q̇_d = ‖Q̇_d‖² has no vector part).

``staged`` gives the same derivatives at a fraction of the work for a command built in stages,
``c = command(F, ψ_d)`` of a law's virtual acceleration ``F = law(y, r)``, with the reference ``r``
(p_d, ṗ_d, p̈_d) and the yaw ψ_d known in closed form with their derivatives, and a field that
needs only what the stages computed, ``ẏ = field(y, command aux, law aux)``:

    Ḟ = D law [ẏ, ṙ]                       first order, through the law only
    ÿ = D field [ẏ, (command aux)˙, (law aux)˙]
    F̈ = D² law [(ẏ, ṙ), (ẏ, ṙ)] + D law [ÿ, r̈]
    ċ, c̈ likewise of ``command`` along (F, ψ_d), (Ḟ, ψ̇_d), (F̈, ψ̈_d), or any closed form of them
    that the caller passes (``attitude_rates``: ω_d, ω̇_d of the desired attitude)

Each second derivative is ``along_path``: two nested jvps in one scalar over a small map, never
through the field; ``along`` stays the oracle (tests hold the two to 1e-12 in float64).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxquad.math import quaternion as quat

__all__ = ["METHODS", "along", "along_path", "body_rates", "staged"]

METHODS = ("staged", "nested_jvp")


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


def along_path(fn, x, x_dot, x_ddot):
    """``(f, ḟ, f̈, aux)`` of ``fn(x) -> (f, aux)`` along a curve through ``x`` with velocity ``x_dot`` and
    acceleration ``x_ddot`` (pytrees shaped like ``x``): ``ḟ = Df[ẋ]``, ``f̈ = D²f[ẋ, ẋ] + Df[ẍ]``, as the
    derivatives at s = 0 of ``fn(x + s ẋ + s²/2 ẍ)``."""
    zero = jnp.zeros((), jax.tree.leaves(x)[0].dtype)
    one = jnp.ones_like(zero)

    def on_path(s):
        return fn(jax.tree.map(lambda a, da, dda: a + s * da + (0.5 * s * s) * dda, x, x_dot, x_ddot))

    def first(s):
        (f, aux), (f_dot, _) = jax.jvp(on_path, (s,), (one,))
        return f_dot, (f, aux)

    f_dot, f_ddot, (f, aux) = jax.jvp(first, (zero,), (one,), has_aux=True)
    return f, f_dot, f_ddot, aux


def staged(law, command, field, y, reference, yaw, command_path=None):
    """``(command_path(F jet, ψ_d jet), law aux)`` of ``c = command(law(y, r), ψ_d)`` along the nominal
    field (module docstring): by default ``(c, ċ, c̈, command aux)``.

    Args:
        law: ``law(y, r) -> (F, law aux)``, F a pytree (the virtual acceleration before any guard).
        command: ``command(F, ψ_d) -> (c, command aux)``.
        field: ``field(y, command aux, law aux) -> ẏ``, a pytree shaped like ``y``.
        y: the pytree of states.
        reference: ``(r, ṙ, r̈)``, the law's reference input and its two time derivatives (pytrees).
        yaw: ``(ψ_d, ψ̇_d, ψ̈_d)`` () arrays.
        command_path: ``command_path((F, Ḟ, F̈), (ψ_d, ψ̇_d, ψ̈_d))``, the command's derivatives along
            the curve in whatever form the caller needs (``attitude_rates`` gives ω_d, ω̇_d in closed
            form); default ``along_path`` of ``command``, ``(c, ċ, c̈, command aux)``.
    """
    r, r_dot, r_ddot = reference
    accel, law_aux = law(y, r)
    _, command_aux = command(accel, yaw[0])
    y_dot = field(y, command_aux, law_aux)
    (_, law_aux), (accel_dot, law_aux_dot) = jax.jvp(law, (y, r), (y_dot, r_dot))
    _, (_, command_aux_dot) = jax.jvp(command, (accel, yaw[0]), (accel_dot, yaw[1]))
    _, y_ddot = jax.jvp(field, (y, command_aux, law_aux), (y_dot, command_aux_dot, law_aux_dot))
    _, _, accel_ddot, _ = along_path(lambda args: law(*args), (y, r), (y_dot, r_dot), (y_ddot, r_ddot))
    if command_path is None:
        command_path = lambda accel_jet, yaw_jet: along_path(lambda args: command(*args), *zip(accel_jet, yaw_jet))
    return command_path((accel, accel_dot, accel_ddot), yaw), law_aux


def body_rates(q_des, q_des_dot, q_des_ddot):
    """``(ω_d, ω̇_d)``: Vector3s in the desired body frame [rad/s], [rad/s²] (module docstring)."""
    conj = quat.conjugate(q_des)
    return 2.0 * quat.multiply(conj, q_des_dot).vector, 2.0 * quat.multiply(conj, q_des_ddot).vector
