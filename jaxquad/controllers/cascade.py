"""The paper's closed loop: QABC position control cascaded into QASMC attitude control.

The attitude loop needs ω_d and ω̇_d of the desired attitude Q_d, which the position loop makes
from (p, v, ψ̂, t). Both come exactly by forward-mode AD (D27) along the controller's nominal
vector field on ``y = (p, v, ψ̂, Q, ω)``:

    ṗ = v,   v̇ = g e3 − (ℑ/m0) R(Q) e3,   ψ̂̇ = η ∘ ṽ²,   Q̇ = ½ Q ⊗ [0, ω],   ω̇ = 0

    Q̇_d = jvp(Q_d, f),   Q̈_d = jvp(Q̇_d, f),   ω_d = 2 vec(Q_d* ⊗ Q̇_d),   ω̇_d = 2 vec(Q_d* ⊗ Q̈_d)

Q̈_d needs v̈, hence Ṙ = R[ω]× (the state ω) but never ω̇, so the ω̇ entry of f does not matter
and there is no algebraic loop with τ. ``PositionOptions.feedforward`` chooses how: ``"staged"``
(``feedforward.staged``: closed-form p_d^(k), one jvp of the law, second order only over the law and
the guard, then ω_d, ω̇_d in closed form from the jets of F and ψ_d, ``attitude_rates``) or
``"nested_jvp"`` (``feedforward.along``, reference derivatives as jvps of p_d(t) itself), the oracle,
which gives the same values to round-off.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, NamedTuple

import jax.numpy as jnp

from jaxquad import trajectories
from jaxquad.controllers import attitude_rates, feedforward, qabc, qasmc
from jaxquad.controllers.base import Controller, Diagnostics
from jaxquad.controllers.thrust_vector import limited_command, reference_motions, thrust_vector
from jaxquad.math import quaternion as quat
from jaxquad.math.vector import Vector3
from jaxquad.plant.dynamics import Command

__all__ = [
    "CascadeGains",
    "CascadeOptions",
    "CascadeState",
    "DesiredAttitude",
    "desired_attitude",
    "qabc_qasmc",
    "staged_position_loop",
]


class CascadeGains(NamedTuple):
    """Gains of the cascade: ``position`` (PositionGains) and ``attitude`` (AttitudeGains)."""

    position: qabc.PositionGains
    attitude: qasmc.AttitudeGains


class CascadeState(NamedTuple):
    """Adaptive estimates: ``psi_hat`` ψ̂ [1/s] and ``Lambda_hat`` Λ̂ [N m] (Vector3s), ``mass_hat`` m̂ ()
    [kg] (``qabc.mass_hat_rate``; m0 throughout when γm = 0)."""

    psi_hat: Annotated[Vector3, "1/s"]
    Lambda_hat: Annotated[Vector3, "N m"]
    mass_hat: Annotated[jnp.ndarray, "kg"]


@dataclass(frozen=True)
class CascadeOptions:
    """Static options: ``position`` (PositionOptions) and ``attitude`` (AttitudeOptions)."""

    position: qabc.PositionOptions = field(default_factory=qabc.PositionOptions)
    attitude: qasmc.AttitudeOptions = field(default_factory=qasmc.AttitudeOptions)


class DesiredAttitude(NamedTuple):
    """Output of the position loop with its exact time derivatives (module docstring).

    Attributes:
        quat_des: Quaternion Q_d; omega_des: ω_d [rad/s]; omega_des_dot: ω̇_d [rad/s²].
        thrust: () ℑ [N]; vel_err: ṽ [m/s]; pos_des: p_d [m]; guard: () flag.
    """

    quat_des: quat.Quaternion
    omega_des: Vector3
    omega_des_dot: Vector3
    thrust: jnp.ndarray
    vel_err: Vector3
    pos_des: Vector3
    guard: jnp.ndarray


def _position_loop(vehicle, options: CascadeOptions, gains: CascadeGains, y, ref, t):
    """Q_d of the position loop at ``y = (p, v, ψ̂, Q, ω)``, with (ℑ, ṽ, p_d, guard) as aux."""
    opts = options.position
    law = lambda r: qabc.virtual_control_at(gains.position, opts.law, y, r)
    target, vel_err = thrust_vector(vehicle, opts, law, ref, t, opts.attitude_command)
    return target.quat_des, (target.thrust, vel_err, target.pos_des, target.guard)


def staged_position_loop(
    vehicle, options: qabc.PositionOptions, gains: qabc.PositionGains, command, y, ref, t, command_path=None
):
    """``(command along the loop, ṽ, p_d)`` of QABC's position loop at ``y = (p, v, ψ̂, Q, ω)`` and ``t`` [s]
    by ``feedforward.staged``, for the command ``command(F, ψ_d) -> (c, (ℑ, F after the guard, guard))``
    of F before the guard (``limited_command`` or one built on it) and ``feedforward.staged``'s
    ``command_path`` (default: ``(c, ċ, c̈, command aux)``); the other arguments as ``desired_attitude``."""
    law = lambda y, r: qabc.virtual_control_at(gains, options.law, y, r)
    field = lambda y, command_aux, vel_err: qabc.nominal_rates(vehicle, gains, y, command_aux[0], vel_err)
    motions = reference_motions(ref, t)
    along, vel_err = feedforward.staged(
        law, command, field, y, motions, trajectories.yaw_derivatives(ref, t), command_path
    )
    return along, vel_err, motions[0].pos


def desired_attitude(
    vehicle, options: CascadeOptions, gains: CascadeGains, y, ref, t, omega_dot=None
) -> DesiredAttitude:
    """The position loop at ``y = (p, v, ψ̂, Q, ω)`` with exact ω_d and ω̇_d (module docstring).

    Args:
        vehicle: the nominal Vehicle (m0, g).
        options: CascadeOptions (static).
        gains: CascadeGains.
        y: tuple (p [m], v [m/s], ψ̂ [1/s] (Vector3s), Q (Quaternion), ω [rad/s] (Vector3)).
        ref: trajectories.Reference.
        t: () time [s].
        omega_dot: the ω̇ entry of the nominal field (default 0); ω̇_d does not depend on it.
    """
    opts = options.position
    if opts.feedforward == "staged":
        command = lambda accel, yaw: limited_command(vehicle, opts, accel, yaw, opts.attitude_command)
        path = lambda accel, yaw: attitude_rates.desired_rates(vehicle, opts, accel, yaw, opts.attitude_command)
        rates, vel_err, pos_des = staged_position_loop(vehicle, opts, gains.position, command, y, ref, t, path)
        return DesiredAttitude(
            rates.quat_des, rates.omega_des, rates.omega_des_dot, rates.thrust, vel_err, pos_des, rates.guard
        )
    outer = lambda y, t: _position_loop(vehicle, options, gains, y, ref, t)
    nominal_field = qabc.nominal_field(outer, vehicle, gains.position, omega_dot)
    q_des, q_des_dot, q_des_ddot, (thrust, vel_err, pos_des, guard) = feedforward.along(outer, nominal_field, y, t)
    omega_des, omega_des_dot = feedforward.body_rates(q_des, q_des_dot, q_des_ddot)
    return DesiredAttitude(q_des, omega_des, omega_des_dot, thrust, vel_err, pos_des, guard)


def qabc_qasmc(vehicle, options: CascadeOptions = CascadeOptions()) -> Controller:
    """QABC + QASMC for the nominal ``vehicle`` (a Vehicle; only m0, J0 and g are used).

    Returns ``Controller(init, step)``; the state is CascadeState (ψ̂, Λ̂, m̂). The position loop makes
    the thrust with the mass estimate m̂ in place of m0 (``qabc``'s mass adaptation).
    """

    def init(gains: CascadeGains) -> CascadeState:
        return CascadeState(
            psi_hat=gains.position.psi_hat0, Lambda_hat=gains.attitude.Lambda_hat0, mass_hat=vehicle.mass
        )

    def step(gains: CascadeGains, state: CascadeState, x, ref, t):
        y = (x.pos, x.vel, state.psi_hat, x.quat, x.omega)
        believed = qabc.believed_vehicle(options.position, vehicle, state.mass_hat)
        des = desired_attitude(believed, options, gains, y, ref, t)
        torque, Lambda_rate, s_bar = qasmc.attitude_torque(
            gains.attitude,
            options.attitude,
            vehicle.inertia,
            state.Lambda_hat,
            x.quat,
            x.omega,
            des.quat_des,
            des.omega_des,
            des.omega_des_dot,
        )
        mass_rate = qabc.mass_hat_rate(
            options.position,
            gains.position,
            state.mass_hat,
            vehicle.mass,
            des.thrust / believed.mass,
            des.vel_err,
            x.quat,
        )
        rate = CascadeState(
            psi_hat=qabc.psi_hat_rate(gains.position, des.vel_err), Lambda_hat=Lambda_rate, mass_hat=mass_rate
        )
        diagnostics = Diagnostics(
            pos_des=des.pos_des, quat_des=des.quat_des, omega_des=des.omega_des, surface=s_bar, guard=des.guard
        )
        return Command(thrust=des.thrust, torque=torque), rate, diagnostics

    return Controller(init=init, step=step)
