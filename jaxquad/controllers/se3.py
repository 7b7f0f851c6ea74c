"""Geometric tracking control on SE(3) (Lee, Leok & McClamroch, "Geometric tracking control of a
quadrotor UAV on SE(3)", CDC 2010), in jaxquad's conventions, which are the paper's: e3 points
down and the thrust f acts along −b3 = −R e3.

Position loop, per axis (k_x, k_v Vector3s), with e_x = p − p_d and e_v = v − ṗ_d:

    A = −k_x ∘ e_x − k_v ∘ e_v − m0 g e3 + m0 p̈_d = m0 (F − g e3),
    F = p̈_d − (k_x ∘ e_x + k_v ∘ e_v)/m0                                   desired acceleration

F passes the singularity guard of ``qabc.limit_virtual_control``; ``qabc.attitude_command`` then
gives the tilt whose b3 = (g e3 − F)/‖g e3 − F‖ = −A/‖A‖, and Q_d = q_tilt ⊗ about_z(ψ_d(t)).
This fixes b1 by a yaw about the tilted b3 rather than by the paper's projection of b1_d onto the
plane normal to b3; any consistent R_d is admissible. The thrust is the paper's projection onto
the current body axis (not ‖A‖): f = −A · R e3 = m0 (g e3 − F) · R(Q) e3, negative beyond 90° of
tilt error (the rollout clips it to 0).

Attitude loop (Lee eq (16)), with Q̃ = Q_d* ⊗ Q and R̃ = R(Q̃) = R_dᵀ R:

    e_R = ½ (R_dᵀ R − Rᵀ R_d)^∨ = 2 q̃0 q̃
    e_Ω = ω − R̃ᵀ ω_d
    τ = −k_R ∘ e_R − k_Ω ∘ e_Ω + ω × J0ω − J0 (ω × R̃ᵀω_d − R̃ᵀω̇_d)

The identity: R_dᵀR − RᵀR_d = R̃ − R̃ᵀ, and in R(Q̃) = (q̃0² − q̃ᵀq̃) I + 2 q̃q̃ᵀ + 2 q̃0 [q̃]× only the
last term is skew, so R̃ − R̃ᵀ = 4 q̃0 [q̃]× and its half's vee is 2 q̃0 q̃ (= sin θ n for a rotation θ
about n; unchanged by Q̃ → −Q̃, so no short-way flip). Lee's Ω̂ RᵀR_d Ω_d is ω × (R̃ᵀω_d).

ω_d and ω̇_d are exact (``feedforward.along``, ``feedforward.body_rates``) along the controller's
nominal field on y = (p, v, Q, ω): ṗ = v, v̇ = g e3 − (f/m0) R(Q) e3, Q̇ = ½ Q ⊗ [0, ω], ω̇ = 0.
Q_d depends on (p, v, t) and f also on Q, so Q̈_d needs Ṙ = R[ω]× but never ω̇.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxquad.controllers import feedforward, qabc
from jaxquad.controllers.base import Controller, Diagnostics
from jaxquad.controllers.thrust_vector import thrust_vector
from jaxquad.math import quaternion as quat
from jaxquad.math.vector import Vector3, cross, dot
from jaxquad.plant.dynamics import Command, translational_acceleration

__all__ = [
    "SE3Gains",
    "SE3State",
    "SE3Target",
    "attitude_target",
    "attitude_torque",
    "default_gains",
    "desired_attitude",
    "nominal_field",
    "rotation_error",
    "se3",
]


class SE3Gains(NamedTuple):
    """Vector3 gains: ``k_x`` [N/m], ``k_v`` [N s/m] per axis of {I}; ``k_R`` [N m/rad], ``k_omega``
    [N m s/rad] per axis of {B}.

    Their scenario keys, units, defaults and ranges are declared once, in ``se3_gains.SE3``.
    """

    k_x: Vector3
    k_v: Vector3
    k_R: Vector3
    k_omega: Vector3


class SE3State(NamedTuple):
    """The law's state: empty, it has no adaptive estimates."""


class SE3Target(NamedTuple):
    """The position loop's output: Q_d (Quaternion); ω_d [rad/s], ω̇_d [rad/s²] (Vector3s in the desired
    body frame); thrust f () [N]; p_d (Vector3, {I}) [m]; guard () flag."""

    quat_des: quat.Quaternion
    omega_des: Vector3
    omega_des_dot: Vector3
    thrust: jnp.ndarray
    pos_des: Vector3
    guard: jnp.ndarray


def default_gains(vehicle, dtype=jnp.float64) -> SE3Gains:
    """Gains scaled to ``vehicle``: k_x = m0 ω_n², k_v = 2ζ m0 ω_n, k_R = J0 ω_a², k_Ω = 2ζ_a J0 ω_a.

    ω_n = 2.5 rad/s, ζ = 0.9 for position; ω_a = 8 rad/s, ζ_a = 0.9 for attitude (Lee's values,
    k_x = 16 m, k_v = 5.6 m, are ω_n = 4 rad/s, ζ = 0.7). Linearised about hover on the nominal plant
    each position axis is ë = −ω_n² e − 2ζω_n ė and each attitude axis θ̈ = −ω_a² θ − 2ζ_a ω_a θ̇.

    Args:
        vehicle: Vehicle, its m0 [kg] and diag J0 [kg m²] set the scale.
        dtype: float dtype of the gains.
    """
    mass = jnp.asarray(vehicle.mass, dtype)
    inertia = vehicle.inertia.map(lambda j: jnp.asarray(j, dtype))
    position_rate, position_damping, attitude_rate, attitude_damping = 2.5, 0.9, 8.0, 0.9
    k_x = mass * position_rate**2
    k_v = mass * 2.0 * position_damping * position_rate
    return SE3Gains(
        k_x=Vector3(k_x, k_x, k_x),
        k_v=Vector3(k_v, k_v, k_v),
        k_R=inertia * attitude_rate**2,
        k_omega=inertia * (2.0 * attitude_damping * attitude_rate),
    )


def attitude_target(vehicle, options: qabc.GuardOptions, gains: SE3Gains, y, ref, t):
    """Q_d (Quaternion) of the position loop, with ``(f, F, p_d, guard)`` as aux (module docstring).

    Args:
        vehicle: the nominal Vehicle (m0, g).
        options: qabc.GuardOptions (static).
        gains: SE3Gains.
        y: tuple (p [m], v [m/s] (Vector3s in {I}), Q (Quaternion), ω [rad/s] (Vector3 in {B})).
        ref: trajectories.Reference.
        t: () time [s].

    Returns:
        Q_d, and aux: thrust f () [N], F after the guard (Vector3, {I}) [m/s²], p_d (Vector3) [m],
        guard ().
    """
    pos, vel, q, _ = y
    law = lambda r: (r.acc - (gains.k_x * (pos - r.pos) + gains.k_v * (vel - r.vel)) / vehicle.mass, None)
    target, _ = thrust_vector(vehicle, options, law, ref, t)
    lift = -target.accel
    lift = lift._replace(z=lift.z + vehicle.gravity)  # g e3 − F = −A/m0
    thrust = vehicle.mass * dot(lift, quat.thrust_direction(q))
    return target.quat_des, (thrust, target.accel, target.pos_des, target.guard)


def nominal_field(vehicle, options: qabc.GuardOptions, gains: SE3Gains, y, ref, t):
    """``ẏ = (v, g e3 − (f/m0) R(Q) e3, ½ Q ⊗ [0, ω], 0)`` (arguments as ``attitude_target``)."""
    _, vel, q, omega = y
    _, (thrust, _, _, _) = attitude_target(vehicle, options, gains, y, ref, t)
    accel = translational_acceleration(q, thrust, vehicle.mass, vehicle.gravity)
    return vel, accel, quat.kinematics(q, omega), jax.tree.map(jnp.zeros_like, omega)


def desired_attitude(vehicle, options: qabc.GuardOptions, gains: SE3Gains, y, ref, t) -> SE3Target:
    """SE3Target: the position loop with exact ω_d, ω̇_d (arguments as ``attitude_target``)."""
    command = lambda y, t: attitude_target(vehicle, options, gains, y, ref, t)
    field = lambda y, t: nominal_field(vehicle, options, gains, y, ref, t)
    q_des, q_des_dot, q_des_ddot, (thrust, _, pos_des, guard) = feedforward.along(command, field, y, t)
    omega_des, omega_des_dot = feedforward.body_rates(q_des, q_des_dot, q_des_ddot)
    return SE3Target(q_des, omega_des, omega_des_dot, thrust, pos_des, guard)


def rotation_error(q_err: quat.Quaternion) -> Vector3:
    """``e_R = ½ (R̃ − R̃ᵀ)^∨ = 2 q̃0 q̃`` (Vector3, {B}) [-] of ``Q̃ = Q_d* ⊗ Q`` (module docstring)."""
    return 2.0 * q_err.w * q_err.vector


def attitude_torque(gains: SE3Gains, inertia, q, omega, q_des, omega_des, omega_des_dot) -> Vector3:
    """Body torque τ (Vector3, {B}) [N m] of Lee eq (16) (module docstring).

    Args:
        gains: SE3Gains.
        inertia: Vector3, nominal diag J0 in {B} [kg m²].
        q: Quaternion Q; omega: Vector3 ω in {B} [rad/s].
        q_des: Quaternion Q_d; omega_des: Vector3 ω_d [rad/s]; omega_des_dot: Vector3 ω̇_d [rad/s²].
    """
    q_err = quat.multiply(quat.conjugate(q_des), q)
    omega_des_body = quat.rotate(quat.conjugate(q_err), omega_des)  # R̃ᵀ ω_d
    omega_des_dot_body = quat.rotate(quat.conjugate(q_err), omega_des_dot)
    omega_err = omega - omega_des_body
    return (
        -gains.k_R * rotation_error(q_err)
        - gains.k_omega * omega_err
        + cross(omega, inertia * omega)
        - inertia * (cross(omega, omega_des_body) - omega_des_dot_body)
    )


def se3(vehicle, options: qabc.GuardOptions = qabc.GuardOptions()) -> Controller:
    """Lee's geometric controller for the nominal ``vehicle`` (a Vehicle; m0, J0, g); no internal state.

    Returns ``Controller(init, step)``; the state is the empty SE3State.
    """

    def init(gains: SE3Gains) -> SE3State:
        del gains
        return SE3State()

    def step(gains: SE3Gains, state, x, ref, t):
        del state
        y = (x.pos, x.vel, x.quat, x.omega)
        target = desired_attitude(vehicle, options, gains, y, ref, t)
        torque = attitude_torque(
            gains, vehicle.inertia, x.quat, x.omega, target.quat_des, target.omega_des, target.omega_des_dot
        )
        zero = jax.tree.map(jnp.zeros_like, x.omega)
        diagnostics = Diagnostics(
            pos_des=target.pos_des,
            quat_des=target.quat_des,
            omega_des=target.omega_des,
            surface=zero,
            guard=target.guard,
        )
        return Command(thrust=target.thrust, torque=torque), SE3State(), diagnostics

    return Controller(init=init, step=step)
