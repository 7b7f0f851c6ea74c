"""ZYX (yaw–pitch–roll) Euler angles η = (φ, θ, ψ): the attitude representation of Euler-angle designs.

    R(η) = Rz(ψ) Ry(θ) Rx(φ),   φ, ψ ∈ (−π, π],   θ ∈ [−π/2, π/2]

From a unit quaternion (the entries of R(Q), ``jaxquad.math.quaternion``), written homogeneous of degree
two in Q so that the angles do not change when Q is scaled:

    φ = atan2(R32, R33),   θ = atan2(−R31, √(R11² + R21²)),   ψ = atan2(R21, R11)

(θ by atan2 rather than asin(−R31): asin has an infinite derivative at ±1). The Euler kinematics,
with ω in {B}:

    η̇ = W(η) ω,   W = [[1, sφ tθ, cφ tθ], [0, cφ, −sφ], [0, sφ/cθ, cφ/cθ]]
    ω = W⁻¹(η) η̇,  W⁻¹ = [[1, 0, −sθ], [0, cφ, sφ cθ], [0, −sφ, cφ cθ]]

W is singular at θ = ±π/2 (gimbal lock: ‖W‖ grows like 1/cos θ, and φ, ψ are not defined there),
W⁻¹ is defined everywhere. Nothing here guards the singularity of W: where cos θ = 0 its entries
are not finite. A 3×3 matrix is a tuple of its three rows, each a Vector3.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxquad.math.quaternion import Quaternion
from jaxquad.math.smooth import safe_sqrt
from jaxquad.math.vector import Vector3, dot

__all__ = [
    "apply",
    "body_rates",
    "euler_rates",
    "from_quaternion",
    "inverse_rate_matrix",
    "rate_matrix",
    "to_quaternion",
    "wrap",
]


def _atan2(y, x):
    """``atan2(y, x)`` with the value 0 and a zero (not NaN) derivative at ``x = y = 0``."""
    defined = (x * x + y * y) > 0.0
    return jnp.where(defined, jnp.arctan2(y, jnp.where(defined, x, 1.0)), 0.0)


def from_quaternion(q: Quaternion) -> Vector3:
    """Euler angles η = (φ, θ, ψ) [rad] of the attitude Q (body to inertial; module docstring)."""
    w, x, y, z = q
    r11 = w * w + x * x - y * y - z * z
    r21 = 2.0 * (x * y + w * z)
    r31 = 2.0 * (x * z - w * y)
    r32 = 2.0 * (y * z + w * x)
    r33 = w * w - x * x - y * y + z * z
    return Vector3(_atan2(r32, r33), _atan2(-r31, safe_sqrt(r11 * r11 + r21 * r21)), _atan2(r21, r11))


def to_quaternion(eta: Vector3) -> Quaternion:
    """The unit quaternion ``Qz(ψ) ⊗ Qy(θ) ⊗ Qx(φ)`` of Euler angles η [rad]."""
    cr, sr = jnp.cos(0.5 * eta.x), jnp.sin(0.5 * eta.x)
    cp, sp = jnp.cos(0.5 * eta.y), jnp.sin(0.5 * eta.y)
    cy, sy = jnp.cos(0.5 * eta.z), jnp.sin(0.5 * eta.z)
    return Quaternion(
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )


def rate_matrix(eta: Vector3):
    """Rows of W(φ, θ) with ``η̇ = W ω`` (module docstring); not finite where cos θ = 0."""
    sr, cr = jnp.sin(eta.x), jnp.cos(eta.x)
    tp, secp = jnp.tan(eta.y), 1.0 / jnp.cos(eta.y)
    one, zero = jnp.ones_like(sr), jnp.zeros_like(sr)
    return Vector3(one, sr * tp, cr * tp), Vector3(zero, cr, -sr), Vector3(zero, sr * secp, cr * secp)


def inverse_rate_matrix(eta: Vector3):
    """Rows of W⁻¹(φ, θ) with ``ω = W⁻¹ η̇`` (module docstring); defined for every η."""
    sr, cr = jnp.sin(eta.x), jnp.cos(eta.x)
    sp, cp = jnp.sin(eta.y), jnp.cos(eta.y)
    one, zero = jnp.ones_like(sr), jnp.zeros_like(sr)
    return Vector3(one, zero, -sp), Vector3(zero, cr, sr * cp), Vector3(zero, -sr, cr * cp)


def apply(rows, v: Vector3) -> Vector3:
    """The product ``M v`` of a matrix given by its rows (three Vector3s) and a Vector3."""
    return Vector3(*(dot(row, v) for row in rows))


def euler_rates(eta: Vector3, omega: Vector3) -> Vector3:
    """``η̇ = W(η) ω`` [rad/s] from the body rate ω in {B} [rad/s]."""
    return apply(rate_matrix(eta), omega)


def body_rates(eta: Vector3, eta_dot: Vector3) -> Vector3:
    """``ω = W⁻¹(η) η̇``, the body rate in {B} [rad/s], from the Euler rates η̇ [rad/s]."""
    return apply(inverse_rate_matrix(eta), eta_dot)


def wrap(angle):
    """An angle [rad] wrapped to (−π, π] (derivative 1 away from the jumps); any shape."""
    return jnp.pi - jnp.mod(jnp.pi - angle, 2.0 * jnp.pi)
