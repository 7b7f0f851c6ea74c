"""Unit quaternions: Hamilton product, scalar first, body to inertial.

One convention, used everywhere in jaxquad:

* ``Q = [q0, q1, q2, q3]`` with scalar part ``q0`` first (Hamilton algebra, ``ij = k``).
* ``Q`` maps body vectors to inertial ones: ``x_I = R(Q) x_B``.
* ``Q ⊗ P = [q0 p0 − q·p ; q0 p + p0 q + q × p]`` and ``Q* = [q0, −q]``.
* ``R(Q) = (q0² − qᵀq) I + 2 q qᵀ + 2 q0 [q]×`` (eqR with D1 applied).
* Kinematics ``Q̇ = ½ Q ⊗ [0, ω]`` with ``ω`` in {B}, so ``Ṙ = R [ω]×`` (D2).

A quaternion is a ``Quaternion(w, x, y, z)`` of same-shape arrays, in the component form of
``jaxquad.math.vector``; ``from_array`` and ``stack`` convert to and from ``[..., 4]`` arrays.
SciPy's ``Rotation`` stores quaternions scalar last: ``[q1, q2, q3, q0]``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax.numpy as jnp

from jaxquad.math import elementary
from jaxquad.math.smooth import safe_sqrt
from jaxquad.math.vector import Vector3, cross, dot
from jaxquad.math.vector import norm as vector_norm

__all__ = [
    "Quaternion",
    "about_z",
    "angle",
    "conjugate",
    "from_axis_angle",
    "kinematics",
    "multiply",
    "norm",
    "normalize",
    "rotate",
    "rotation_matrix",
    "thrust_direction",
]


class Quaternion(NamedTuple):
    """``Q = w + x i + y j + z k`` (scalar ``w`` = q0 first) of same-shape arrays."""

    w: Any
    x: Any
    y: Any
    z: Any

    @property
    def vector(self) -> Vector3:
        """The vector part ``q = (q1, q2, q3)``."""
        return Vector3(self.x, self.y, self.z)

    @classmethod
    def from_parts(cls, scalar, vector: Vector3) -> Quaternion:
        """``[scalar, vector]``."""
        return cls(scalar, vector.x, vector.y, vector.z)

    def scale(self, factor) -> Quaternion:
        """``factor · Q`` (component-wise)."""
        return Quaternion(factor * self.w, factor * self.x, factor * self.y, factor * self.z)

    def stack(self):
        """The components as one array ``[..., 4]``, scalar first."""
        return jnp.stack(list(self), axis=-1)

    @classmethod
    def from_array(cls, array) -> Quaternion:
        """Split an array whose last axis has length 4 (scalar first) into components."""
        array = jnp.asarray(array)
        return cls(array[..., 0], array[..., 1], array[..., 2], array[..., 3])


def multiply(a: Quaternion, b: Quaternion) -> Quaternion:
    """Hamilton product ``a ⊗ b = [a0 b0 − a·b ; a0 b + b0 a + a × b]``."""
    av, bv = a.vector, b.vector
    return Quaternion.from_parts(a.w * b.w - dot(av, bv), a.w * bv + b.w * av + cross(av, bv))


def conjugate(q: Quaternion) -> Quaternion:
    """Conjugate ``Q* = [q0, −q]``, the inverse of a unit quaternion."""
    return Quaternion(q.w, -q.x, -q.y, -q.z)


def rotate(q: Quaternion, v: Vector3) -> Vector3:
    """``R(Q) v`` without forming the matrix: ``v + 2 q0 (q × v) + 2 q × (q × v)``."""
    t = 2.0 * cross(q.vector, v)
    return v + q.w * t + cross(q.vector, t)


def rotation_matrix(q: Quaternion):
    """``R(Q)`` (eqR, D1) as a ``[..., 3, 3]`` array, body to inertial: column j is ``R(Q) e_j``."""
    one, zero = jnp.ones_like(q.w), jnp.zeros_like(q.w)
    columns = [
        rotate(q, e).stack() for e in (Vector3(one, zero, zero), Vector3(zero, one, zero), Vector3(zero, zero, one))
    ]
    return jnp.stack(columns, axis=-1)


def thrust_direction(q: Quaternion) -> Vector3:
    """Third column of ``R(Q)``: ``R(Q) e3 = [2(q1q3+q0q2), 2(q2q3−q0q1), q0²−q1²−q2²+q3²]``."""
    return Vector3(
        2.0 * (q.x * q.z + q.w * q.y), 2.0 * (q.y * q.z - q.w * q.x), q.w * q.w - q.x * q.x - q.y * q.y + q.z * q.z
    )


def kinematics(q: Quaternion, omega: Vector3) -> Quaternion:
    """``Q̇ = ½ Q ⊗ [0, ω]``: ``q̇0 = −½ qᵀω``, ``q̇ = ½(q0 ω + q × ω)``; ω in {B} [rad/s]."""
    return Quaternion.from_parts(-0.5 * dot(q.vector, omega), 0.5 * (q.w * omega + cross(q.vector, omega)))


def norm(q: Quaternion):
    """``‖Q‖``, with a zero (not NaN) gradient at the origin."""
    return safe_sqrt(q.w * q.w + dot(q.vector, q.vector))


def normalize(q: Quaternion) -> Quaternion:
    """``Q / ‖Q‖``, gradient-safe at the origin (returns the identity there)."""
    size = norm(q)
    positive = size > 0.0
    scaled = q.scale(1.0 / jnp.where(positive, size, 1.0))
    return Quaternion(jnp.where(positive, scaled.w, 1.0), *(jnp.where(positive, c, 0.0) for c in scaled[1:]))


def from_axis_angle(axis: Vector3, angle_rad) -> Quaternion:
    """``[cos(α/2), sin(α/2) n]`` for a rotation by ``α`` [rad] about ``n = axis/‖axis‖``."""
    sin, cos = elementary.sincos(0.5 * angle_rad)
    return Quaternion.from_parts(cos, (sin / vector_norm(axis)) * axis)


def about_z(yaw) -> Quaternion:
    """Rotation about ``e3`` by ``yaw`` [rad]: ``[cos ψ/2, 0, 0, sin ψ/2]``."""
    sin, cos = elementary.sincos(0.5 * yaw)
    zero = jnp.zeros_like(sin)
    return Quaternion(cos, zero, zero, sin)


def angle(q: Quaternion):
    """Rotation angle ``2 arccos|q0|`` in ``[0, π]`` [rad] of a unit quaternion.

    Written as ``2 atan2(‖q‖, |q0|)`` (``elementary.atan2``), which equals it for unit quaternions and
    keeps a finite derivative at the identity, where ``arccos`` has an infinite one.
    """
    return 2.0 * elementary.atan2(vector_norm(q.vector), jnp.abs(q.w))
