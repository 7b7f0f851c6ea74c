"""Unit quaternions: Hamilton product, scalar first, body to inertial.

One convention, used everywhere in jaxquad:

* ``Q = [q0, q1, q2, q3]`` with scalar part ``q0`` first (Hamilton algebra, ``ij = k``).
* ``Q`` maps body vectors to inertial ones: ``x_I = R(Q) x_B``.
* ``Q ⊗ P = [q0 p0 − q·p ; q0 p + p0 q + q × p]`` and ``Q* = [q0, −q]``.
* ``R(Q) = (q0² − qᵀq) I + 2 q qᵀ + 2 q0 [q]×`` (eqR with D1 applied).
* Kinematics ``Q̇ = ½ Q ⊗ [0, ω]`` with ``ω`` in {B}, so ``Ṙ = R [ω]×`` (D2).

SciPy's ``Rotation`` stores quaternions scalar last: ``[q1, q2, q3, q0]``.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxquad.smooth import dot, safe_norm

__all__ = [
    "multiply",
    "conjugate",
    "vector_quaternion",
    "rotation_matrix",
    "rotate",
    "thrust_direction",
    "kinematics",
    "normalize",
    "from_axis_angle",
    "about_z",
    "angle",
    "skew",
]


def skew(v):
    """Cross-product matrix ``[v]×`` with ``[v]× u = v × u``; ``v``: (3,)."""
    zero = jnp.zeros_like(v[0])
    return jnp.array(
        [
            [zero, -v[2], v[1]],
            [v[2], zero, -v[0]],
            [-v[1], v[0], zero],
        ]
    )


def multiply(a, b):
    """Hamilton product ``a ⊗ b = [a0 b0 − a·b ; a0 b + b0 a + a × b]``; (4,), (4,) -> (4,)."""
    a0, av = a[0], a[1:]
    b0, bv = b[0], b[1:]
    scalar = a0 * b0 - dot(av, bv)
    vector = a0 * bv + b0 * av + jnp.cross(av, bv)
    return jnp.concatenate([scalar[None], vector])


def conjugate(q):
    """Conjugate ``Q* = [q0, −q]``, the inverse of a unit quaternion; (4,) -> (4,)."""
    return q * jnp.array([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


def vector_quaternion(v):
    """Pure quaternion ``[0, v]`` of a 3-vector; (3,) -> (4,)."""
    return jnp.concatenate([jnp.zeros_like(v[:1]), v])


def rotation_matrix(q):
    """``R(Q) = (q0² − qᵀq) I + 2 q qᵀ + 2 q0 [q]×`` (eqR, D1): body to inertial; (4,) -> (3, 3)."""
    q0, qv = q[0], q[1:]
    eye = jnp.eye(3, dtype=q.dtype)
    return (q0 * q0 - dot(qv, qv)) * eye + 2.0 * jnp.outer(qv, qv) + 2.0 * q0 * skew(qv)


def rotate(q, v):
    """``R(Q) v`` without forming the matrix; q: (4,), v: (3,) body vector -> (3,) inertial vector."""
    q0, qv = q[0], q[1:]
    t = 2.0 * jnp.cross(qv, v)
    return v + q0 * t + jnp.cross(qv, t)


def thrust_direction(q):
    """Third column of ``R(Q)``: ``R(Q) e3 = [2(q1q3+q0q2), 2(q2q3−q0q1), q0²−q1²−q2²+q3²]``; (4,) -> (3,)."""
    q0, q1, q2, q3 = q[0], q[1], q[2], q[3]
    return jnp.stack(
        [
            2.0 * (q1 * q3 + q0 * q2),
            2.0 * (q2 * q3 - q0 * q1),
            q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3,
        ]
    )


def kinematics(q, omega):
    """``Q̇ = ½ Q ⊗ [0, ω]``: ``q̇0 = −½ qᵀω``, ``q̇ = ½(q0 ω + q × ω)``; q: (4,), omega: (3,) in {B} [rad/s]."""
    q0, qv = q[0], q[1:]
    scalar = -0.5 * dot(qv, omega)
    vector = 0.5 * (q0 * omega + jnp.cross(qv, omega))
    return jnp.concatenate([scalar[None], vector])


def normalize(q):
    """``Q / ‖Q‖``, gradient-safe at the origin (returns the identity there); (4,) -> (4,)."""
    norm = safe_norm(q)
    identity = jnp.zeros_like(q).at[0].set(1.0)
    return jnp.where(norm > 0.0, q / jnp.where(norm > 0.0, norm, 1.0), identity)


def from_axis_angle(axis, angle_rad):
    """``[cos(α/2), sin(α/2) n]`` for a rotation by ``α`` [rad] about the axis ``n = axis/‖axis‖`` (3,)."""
    axis = axis / safe_norm(axis)
    half = 0.5 * angle_rad
    return jnp.concatenate([jnp.cos(half)[None], jnp.sin(half) * axis])


def about_z(yaw):
    """Rotation about ``e3`` by ``yaw`` [rad]: ``[cos ψ/2, 0, 0, sin ψ/2]``; scalar -> (4,)."""
    half = 0.5 * yaw
    zero = jnp.zeros_like(half)
    return jnp.stack([jnp.cos(half), zero, zero, jnp.sin(half)])


def angle(q):
    """Rotation angle ``2 arccos|q0|`` in [0, π] [rad] of a unit quaternion (4,).

    Written as ``2 atan2(‖q‖, |q0|)``, which equals it for unit quaternions and keeps a finite
    derivative at the identity, where ``arccos`` has an infinite one.
    """
    return 2.0 * jnp.arctan2(safe_norm(q[1:]), jnp.abs(q[0]))
