"""Plant vector field: the rigid quadrotor with unknown time-varying mass and inertia (D1, D2, D26).

    ṗ = v
    v̇ = g e3 − (ℑ / m(t)) R(Q) e3                    (eq1 with D1)
    Q̇ = ½ Q ⊗ [0, ω]                                 (eqExRotate; D2)
    J(t) ω̇ = (J(t) ω) × ω + τ − J̇(t) ω               (eqRotate plus the −J̇ω term the paper omits)

Frames: p, v in {I} (NED, z down); ω, τ, J in {B} (FRD); thrust ℑ acts along −z_B.
A vehicle with a rotor model (``jaxquad.plant.rotors``) adds the rotor speeds w to the state, with
ẇ = (w_c − w)/τ_m; its (ℑ, τ) are then those of w.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jaxquad.math import quaternion as quat
from jaxquad.math.quaternion import Quaternion
from jaxquad.math.vector import Vector3, cross

__all__ = ["Command", "PlantState", "plant_derivative", "saturate", "translational_acceleration"]


class PlantState(NamedTuple):
    """State of the rigid body, in component form (``jaxquad.math.vector``).

    Attributes:
        pos: Vector3, position in {I} [m].
        vel: Vector3, velocity in {I} [m/s].
        quat: Quaternion, attitude, unit quaternion body to inertial [-].
        omega: Vector3, angular velocity in {B} [rad/s].
        rotor_speed: (4,) rotor speeds w [rad/s] of a vehicle with a rotor model; None without one.
    """

    pos: Vector3
    vel: Vector3
    quat: Quaternion
    omega: Vector3
    rotor_speed: jnp.ndarray | None = None


class Command(NamedTuple):
    """Actuator command.

    Attributes:
        thrust: () total thrust ℑ along −z_B [N].
        torque: Vector3, body torque τ in {B} [N m].
    """

    thrust: jnp.ndarray
    torque: Vector3


def saturate(command: Command, max_thrust, max_torque):
    """Clip thrust to [0, max_thrust] and each torque to ±max_torque (``inf`` disables a limit).

    Returns the clipped Command and a flag () that is 1.0 where any limit acted.
    """
    clipped = Command(
        thrust=jnp.clip(command.thrust, 0.0, max_thrust),
        torque=Vector3(*(jnp.clip(tau, -limit, limit) for tau, limit in zip(command.torque, max_torque))),
    )
    acted = clipped.thrust != command.thrust
    for limited, given in zip(clipped.torque, command.torque):
        acted = acted | (limited != given)
    return clipped, acted.astype(command.thrust.dtype)


def translational_acceleration(quat_body, thrust, mass, gravity):
    """``v̇ = g e3 − (ℑ/m) R(Q) e3`` (eq1, D1) in {I} [m/s²]; thrust ℑ [N], mass m [kg], g [m/s²]."""
    specific = -(thrust / mass) * quat.thrust_direction(quat_body)
    return specific._replace(z=specific.z + gravity)


def plant_derivative(state: PlantState, command: Command, mass, inertia, inertia_rate, gravity, external=None):
    """Time derivative of the plant state (module docstring).

    Args:
        state: PlantState.
        command: Command applied to the plant.
        mass: () true mass m(t) [kg].
        inertia: Vector3, true principal inertia diag J(t) in {B} [kg m²].
        inertia_rate: Vector3, diag J̇(t) [kg m²/s].
        gravity: () g [m/s²].
        external: optional ``(f_d, τ_d)``, a disturbance force in {I} [N] and torque in {B} [N m]
            (Vector3s), added as ``v̇ += f_d/m`` and ``J ω̇ += τ_d``.

    Returns:
        PlantState of derivatives ``(ṗ, v̇, Q̇, ω̇)``.
    """
    accel = translational_acceleration(state.quat, command.thrust, mass, gravity)
    torque = command.torque
    if external is not None:
        force, external_torque = external
        accel = accel + force / mass
        torque = torque + external_torque
    momentum = inertia * state.omega
    omega_dot = (cross(momentum, state.omega) + torque - inertia_rate * state.omega) / inertia
    return PlantState(pos=state.vel, vel=accel, quat=quat.kinematics(state.quat, state.omega), omega=omega_dot)
