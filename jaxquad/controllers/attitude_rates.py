"""ω_d and ω̇_d of the desired attitude in closed form, from the jets of F and ψ_d.

The position loop's desired attitude is ``Q_d = q_tilt(b) ⊗ about_z(ψ_d)`` (``thrust_vector``), where
q_tilt is the shortest rotation taking e3 to the unit thrust axis

    b = u/s,   u = g e3 − σ F,   s = ‖u‖                  (σ = 1 corrected, D10 and D11; σ = −1 eq23/24)

of the virtual acceleration F after the singularity guard (D12). With the guard's jet (F, Ḟ, F̈)
along the nominal closed loop (``feedforward.staged``), and u̇ = −σ Ḟ, ü = −σ F̈,

    ṡ = bᵀu̇,   ḃ = (u̇ − ṡ b)/s,   b̈ = (ü − (bᵀü + ḃᵀu̇) b − 2 ṡ ḃ)/s

Any rotation R with R e3 = b turns at ω = b × ḃ + (ωᵀb) b in {I}. For the shortest rotation the
twist ωᵀb is λ = −w/(1 + b_z), with w = e3ᵀ(b × ḃ), and the yaw adds ψ̇_d about b, so

    ω_d = R(Q_d)ᵀ (b × ḃ + μ b),                                  μ = λ + ψ̇_d
    ω̇_d = R(Q_d)ᵀ (b × b̈ + μ̇ b + μ ḃ),                           μ̇ = −(ẇ + λ ḃ_z)/(1 + b_z) + ψ̈_d

with ẇ = e3ᵀ(b × b̈), since ω_d = R(Q_d)ᵀ ω and d/dt (R(Q_d)ᵀ ω) = R(Q_d)ᵀ ω̇ − ω_d × ω_d. These are
the ``2 vec(Q_d* ⊗ Q̇_d)`` and ``2 vec(Q_d* ⊗ Q̈_d)`` of D27 without differentiating the map F → Q_d
twice (docs/equations.md, "Desired rates"); ``tests/test_feedforward.py`` holds the two to 1e-12. b_z > 0
wherever the guard keeps F_z below g (corrected command), so 1 + b_z ≥ 1.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jaxquad.controllers import qabc
from jaxquad.controllers.feedforward import along_path
from jaxquad.math import quaternion as quat
from jaxquad.math.vector import Vector3, cross, dot

__all__ = ["DesiredRates", "desired_rates"]


class DesiredRates(NamedTuple):
    """The desired attitude and its body rates (module docstring).

    Attributes:
        quat_des: Quaternion Q_d, body to inertial [-].
        omega_des: Vector3 ω_d in the desired body frame [rad/s].
        omega_des_dot: Vector3 ω̇_d in the desired body frame [rad/s²].
        thrust: () ℑ = m0 s [N].
        accel: Vector3, F after the guard, {I} [m/s²].
        guard: () 1.0 where the guard limited F, else 0.0.
    """

    quat_des: quat.Quaternion
    omega_des: Vector3
    omega_des_dot: Vector3
    thrust: jnp.ndarray
    accel: Vector3
    guard: jnp.ndarray


def desired_rates(vehicle, options, accel, yaw, attitude_command="corrected") -> DesiredRates:
    """Q_d, ω_d, ω̇_d and ℑ from the jets of F before the guard and of ψ_d (module docstring).

    Args:
        vehicle: the nominal Vehicle (m0, g).
        options: static guard options (qabc.GuardOptions or qabc.PositionOptions).
        accel: ``(F, Ḟ, F̈)``, Vector3s in {I} [m/s², m/s³, m/s⁴], F before the guard.
        yaw: ``(ψ_d, ψ̇_d, ψ̈_d)``, () arrays [rad, rad/s, rad/s²].
        attitude_command: one of ``qabc.ATTITUDE_COMMANDS`` (static).
    """
    guard = lambda f: qabc.limit_virtual_control(f, vehicle.gravity, options)
    limited, limited_dot, limited_ddot, active = along_path(guard, *accel)
    thrust, q_tilt = qabc.attitude_command(limited, vehicle.mass, vehicle.gravity, attitude_command)  # checks the kind
    q_des = quat.multiply(q_tilt, quat.about_z(yaw[0]))

    sign = qabc.THRUST_SIGNS[attitude_command]
    u = Vector3(-sign * limited.x, -sign * limited.y, vehicle.gravity - sign * limited.z)
    u_dot, u_ddot = -sign * limited_dot, -sign * limited_ddot
    inverse_s = vehicle.mass / thrust  # 1/s [s²/m]
    b = inverse_s * u
    s_dot = dot(b, u_dot)
    b_dot = inverse_s * (u_dot - s_dot * b)
    b_ddot = inverse_s * (u_ddot - (dot(b, u_ddot) + dot(b_dot, u_dot)) * b - (2.0 * s_dot) * b_dot)

    turn, turn_dot = cross(b, b_dot), cross(b, b_ddot)
    lift = 1.0 / (1.0 + b.z)
    twist = -turn.z * lift
    spin = twist + yaw[1]
    spin_dot = -(turn_dot.z + twist * b_dot.z) * lift + yaw[2]
    to_body = quat.conjugate(q_des)
    omega = quat.rotate(to_body, turn + spin * b)
    omega_dot = quat.rotate(to_body, turn_dot + spin_dot * b + spin * b_dot)
    return DesiredRates(q_des, omega, omega_dot, thrust, limited, active)
