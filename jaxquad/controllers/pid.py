"""Cascaded PID: position PID to a desired acceleration, attitude P to a body-rate setpoint, rate P to torque.

The plain industry default, with the nominal m0, J0 only. Position loop, per inertial axis, with
e_x = p − p_d and the integral state ξ [m s]:

    F = p̈_d − kp ∘ e_x − kd ∘ (v − ṗ_d) − ki ∘ ξ,     ξ̇ = e_x

F passes the singularity guard of ``qabc.limit_virtual_control`` and ``qabc.attitude_command``
turns it into the thrust ℑ = m0 ‖g e3 − F‖ and the tilt q_tilt, so that g e3 − (ℑ/m0) R(Q_d) e3 = F;
Q_d = q_tilt ⊗ about_z(ψ_d(t)). Attitude and rate loops, per body axis:

    Q̃ = Q_d* ⊗ Q (taken with q̃0 ≥ 0),   ω_sp = −k_att ∘ (2 q̃),   τ = J0 ∘ k_rate ∘ (ω_sp − ω)

with no desired-rate feed-forward and no gyroscopic compensation. For a small rotation θ about a
body axis, 2 q̃ ≈ θ, so on the nominal plant θ̈ = −k_rate (θ̇ + k_att θ).
"""

from __future__ import annotations

from typing import Annotated, NamedTuple

import jax
import jax.numpy as jnp

from jaxquad.controllers import qabc, qasmc
from jaxquad.controllers.base import Controller, Diagnostics
from jaxquad.controllers.thrust_vector import ThrustVector, thrust_vector
from jaxquad.math.vector import Vector3
from jaxquad.plant.dynamics import Command

__all__ = ["PIDGains", "PIDState", "attitude_torque", "pid", "position_command", "rate_setpoint"]


class PIDGains(NamedTuple):
    """Gains of the cascade, Vector3s (per inertial axis for kp, ki, kd; per body axis for k_att, k_rate).

    Their scenario keys, units, defaults and ranges are declared once, in ``pid_gains.PID``.

    Attributes:
        kp: position gain [1/s²].
        ki: integral gain [1/s³].
        kd: velocity gain [1/s].
        k_att: attitude gain, rate setpoint per unit 2q̃ [1/s].
        k_rate: rate gain, angular acceleration per unit rate error [1/s].
    """

    kp: Vector3
    ki: Vector3
    kd: Vector3
    k_att: Vector3
    k_rate: Vector3


class PIDState(NamedTuple):
    """``integral``: Vector3, ξ = ∫ (p − p_d) dt in {I} [m s]."""

    integral: Annotated[Vector3, "m s"]


def position_command(vehicle, options: qabc.GuardOptions, gains: PIDGains, integral, pos, vel, ref, t) -> ThrustVector:
    """The ThrustVector (ℑ, Q_d, F, p_d, guard) of the position PID (module docstring).

    Args:
        vehicle: the nominal Vehicle (m0, g).
        options: qabc.GuardOptions (static).
        gains: PIDGains.
        integral: Vector3, ξ [m s]; pos: Vector3, p in {I} [m]; vel: Vector3, v in {I} [m/s].
        ref: trajectories.Reference; t: () time [s].
    """
    law = lambda r: (r.acc - gains.kp * (pos - r.pos) - gains.kd * (vel - r.vel) - gains.ki * integral, None)
    return thrust_vector(vehicle, options, law, ref, t)[0]


def rate_setpoint(gains: PIDGains, q, q_des) -> Vector3:
    """``ω_sp = −k_att ∘ (2 q̃)`` in {B} [rad/s], with Q̃ = Q_d* ⊗ Q taken the short way."""
    return -gains.k_att * (2.0 * qasmc.attitude_error(q, q_des).vector)


def attitude_torque(gains: PIDGains, inertia, omega, omega_setpoint) -> Vector3:
    """``τ = J0 ∘ k_rate ∘ (ω_sp − ω)`` (Vector3, {B}) [N m].

    Args:
        gains: PIDGains.
        inertia: Vector3, nominal diag J0 in {B} [kg m²].
        omega: Vector3, ω in {B} [rad/s]; omega_setpoint: Vector3, ω_sp in {B} [rad/s].
    """
    return inertia * gains.k_rate * (omega_setpoint - omega)


def pid(vehicle, options: qabc.GuardOptions = qabc.GuardOptions()) -> Controller:
    """The cascaded PID for the nominal ``vehicle`` (a Vehicle; m0, J0, g).

    Returns ``Controller(init, step)``; the state is PIDState (the integral ξ [m s]), logged as the
    trajectory's ``estimates.integral``. The diagnostics' ``omega_des`` is the rate
    setpoint ω_sp in {B}: this law computes no desired rate of Q_d.
    """

    def init(gains: PIDGains) -> PIDState:
        return PIDState(integral=jax.tree.map(jnp.zeros_like, gains.kp))

    def step(gains: PIDGains, state: PIDState, x, ref, t):
        target = position_command(vehicle, options, gains, state.integral, x.pos, x.vel, ref, t)
        omega_setpoint = rate_setpoint(gains, x.quat, target.quat_des)
        torque = attitude_torque(gains, vehicle.inertia, x.omega, omega_setpoint)
        zero = jax.tree.map(jnp.zeros_like, x.omega)
        diagnostics = Diagnostics(
            pos_des=target.pos_des, quat_des=target.quat_des, omega_des=omega_setpoint, surface=zero, guard=target.guard
        )
        return Command(thrust=target.thrust, torque=torque), PIDState(integral=x.pos - target.pos_des), diagnostics

    return Controller(init=init, step=step)
