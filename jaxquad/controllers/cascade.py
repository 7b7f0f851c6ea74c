"""The paper's closed loop: QABC position control cascaded into QASMC attitude control.

``outer_loop.cascade`` of QABC's position loop (``outer_loop.position_loop``) into QASMC's attitude law
(``qasmc.attitude_torque``), with the desired attitude written as the quaternion Q_d (``QUATERNION``):
the position loop hands the attitude loop Q_d and its exact ω_d, ω̇_d (D27; ``attitude_rates`` in
closed form with the staged feed-forward, ``feedforward.body_rates`` of the nested jvps otherwise).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, NamedTuple

import jax.numpy as jnp

from jaxquad.controllers import attitude_rates, feedforward, outer_loop, qabc, qasmc
from jaxquad.controllers.base import Controller
from jaxquad.math import quaternion as quat
from jaxquad.math.vector import Vector3

__all__ = [
    "QUATERNION",
    "CascadeGains",
    "CascadeOptions",
    "CascadeState",
    "DesiredAttitude",
    "attitude_loop",
    "desired_attitude",
    "qabc_qasmc",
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
    """The position loop's ``outer_loop.Target`` in ``QUATERNION`` coordinates.

    Attributes:
        quat_des: Quaternion Q_d; omega_des: ω_d [rad/s]; omega_des_dot: ω̇_d [rad/s²] (desired body frame).
        thrust: () ℑ [N]; vel_err: ṽ [m/s]; pos_des: p_d [m]; guard: () flag.
    """

    quat_des: quat.Quaternion
    omega_des: Vector3
    omega_des_dot: Vector3
    thrust: jnp.ndarray
    vel_err: Vector3
    pos_des: Vector3
    guard: jnp.ndarray


def _rates(vehicle, options, accel, yaw, attitude_command):
    """``attitude_rates.desired_rates`` in the form of ``Coordinates.path``."""
    rates = attitude_rates.desired_rates(vehicle, options, accel, yaw, attitude_command)
    return rates.quat_des, rates.omega_des, rates.omega_des_dot, (rates.thrust, rates.accel, rates.guard)


QUATERNION = outer_loop.Coordinates(
    attitude=lambda vehicle, q_des, accel, yaw: q_des,
    diagnose=lambda q_des, omega_des: (q_des, omega_des),
    rates=feedforward.body_rates,
    path=_rates,
)


def desired_attitude(
    vehicle, options: CascadeOptions, gains: CascadeGains, y, ref, t, omega_dot=None
) -> DesiredAttitude:
    """The position loop at ``y = (p, v, ψ̂, Q, ω)`` with exact ω_d and ω̇_d (``outer_loop.desired``).

    Args:
        vehicle: the nominal Vehicle (m0, g).
        options: CascadeOptions (static).
        gains: CascadeGains.
        y: tuple (p [m], v [m/s], ψ̂ [1/s] (Vector3s), Q (Quaternion), ω [rad/s] (Vector3)).
        ref: trajectories.Reference.
        t: () time [s].
        omega_dot: the ω̇ entry of the nominal field (default 0); ω̇_d does not depend on it.
    """
    return DesiredAttitude(
        *outer_loop.desired(vehicle, options.position, gains.position, QUATERNION, y, ref, t, omega_dot)
    )


def attitude_loop(vehicle, options: qasmc.AttitudeOptions) -> outer_loop.AttitudeLoop:
    """QASMC (``qasmc.attitude_torque``) for the nominal J0 of ``vehicle`` as an inner loop; its field is
    ``Lambda_hat`` Λ̂, its surface s̄."""

    def init(gains: qasmc.AttitudeGains) -> dict:
        return {"Lambda_hat": gains.Lambda_hat0}

    def step(gains: qasmc.AttitudeGains, state, x, target: outer_loop.Target):
        torque, Lambda_rate, s_bar = qasmc.attitude_torque(
            gains,
            options,
            vehicle.inertia,
            state.Lambda_hat,
            x.quat,
            x.omega,
            target.attitude,
            target.rate,
            target.rate_dot,
        )
        return torque, {"Lambda_hat": Lambda_rate}, s_bar

    return outer_loop.AttitudeLoop(init=init, step=step, coordinates=QUATERNION)


def qabc_qasmc(vehicle, options: CascadeOptions = CascadeOptions()) -> Controller:
    """QABC + QASMC for the nominal ``vehicle`` (a Vehicle; only m0, J0 and g are used).

    Returns ``Controller(init, step)``; the state is CascadeState (ψ̂, Λ̂, m̂). The position loop makes
    the thrust with the mass estimate m̂ in place of m0 (``qabc``'s mass adaptation).
    """
    outer = outer_loop.position_loop(vehicle, options.position)
    return outer_loop.cascade(outer, attitude_loop(vehicle, options.attitude), CascadeState)
