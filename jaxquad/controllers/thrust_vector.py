"""The opening every position loop shares: reference derivatives, a law's virtual acceleration, the
singularity guard, the thrust and the desired attitude with the reference yaw.

With p_d, ṗ_d, p̈_d exact time derivatives of the reference (``trajectories.time_derivatives``), a
law gives the virtual acceleration F [m/s²] (QABC's D5, SE(3)'s, the PID's); then

    F ← limit_virtual_control(F)                                  singularity guard (D12)
    ℑ, q_tilt = attitude_command(F)                               thrust and tilt (D10, D11)
    Q_d = q_tilt ⊗ about_z(ψ_d(t))                                 the reference yaw

so that ``g e3 − (ℑ/m0) R(Q_d) e3 = F`` (``qabc``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp

from jaxquad import trajectories
from jaxquad.controllers import qabc
from jaxquad.math import quaternion as quat
from jaxquad.math.vector import Vector3

__all__ = ["ReferenceMotion", "ThrustVector", "limited_command", "reference_motions", "thrust_vector"]


class ReferenceMotion(NamedTuple):
    """The reference at time t: ``pos`` p_d [m], ``vel`` ṗ_d [m/s], ``acc`` p̈_d [m/s²] (Vector3s, {I})."""

    pos: Vector3
    vel: Vector3
    acc: Vector3


class ThrustVector(NamedTuple):
    """The position loop's command (module docstring).

    Attributes:
        accel: Vector3, F after the guard, {I} [m/s²].
        thrust: () ℑ = m0 ‖g e3 − F‖ [N].
        quat_des: Quaternion Q_d, body to inertial [-].
        yaw: () ψ_d [rad].
        pos_des: Vector3, p_d in {I} [m].
        guard: () 1.0 where the guard limited F, else 0.0.
    """

    accel: Vector3
    thrust: jnp.ndarray
    quat_des: quat.Quaternion
    yaw: jnp.ndarray
    pos_des: Vector3
    guard: jnp.ndarray


def reference_motions(ref, t) -> tuple[ReferenceMotion, ReferenceMotion, ReferenceMotion]:
    """The ReferenceMotion at ``t`` [s] and its first two time derivatives, in closed form
    (``trajectories.position_derivatives``: p_d … p_d⁽⁴⁾)."""
    p = trajectories.position_derivatives(ref, t, 4)
    return ReferenceMotion(*p[0:3]), ReferenceMotion(*p[1:4]), ReferenceMotion(*p[2:5])


def limited_command(vehicle, options, accel, yaw, attitude_command="corrected"):
    """``(Q_d, (ℑ, F after the guard, guard flag))`` of F before the guard (Vector3, {I}) [m/s²] and the
    yaw ψ_d () [rad]: the guard, thrust and attitude of the module docstring (arguments as
    ``thrust_vector``)."""
    accel, guard = qabc.limit_virtual_control(accel, vehicle.gravity, options)
    thrust, q_tilt = qabc.attitude_command(accel, vehicle.mass, vehicle.gravity, attitude_command)
    return quat.multiply(q_tilt, quat.about_z(yaw)), (thrust, accel, guard)


def thrust_vector(vehicle, options, virtual_control: Callable, ref, t, attitude_command="corrected"):
    """``(ThrustVector, aux)`` of a position law at time ``t`` [s] (module docstring).

    Args:
        vehicle: the nominal Vehicle (m0, g).
        options: static guard options with ``max_tilt`` [rad] and ``vertical_margin`` δ [m/s²]
            (qabc.GuardOptions or qabc.PositionOptions).
        virtual_control: ``virtual_control(ReferenceMotion) -> (F (Vector3, {I}) [m/s²], aux)``, the
            law's acceleration before the guard and whatever else it computed (any pytree).
        ref: trajectories.Reference.
        t: () time [s].
        attitude_command: one of ``qabc.ATTITUDE_COMMANDS`` (static).
    """
    motion = ReferenceMotion(*trajectories.time_derivatives(lambda s: trajectories.position(ref, s), t, 2))
    accel, aux = virtual_control(motion)
    yaw = trajectories.yaw(ref, t)
    q_des, (thrust, accel, guard) = limited_command(vehicle, options, accel, yaw, attitude_command)
    return ThrustVector(accel, thrust, q_des, yaw, motion.pos, guard), aux
