"""Plant vector field: the rigid quadrotor with unknown time-varying mass and inertia (D1, D2, D26).

    ṗ = v
    v̇ = g e3 − (ℑ / m(t)) R(Q) e3                    (eq1 with D1)
    Q̇ = ½ Q ⊗ [0, ω]                                 (eqExRotate; D2)
    J(t) ω̇ = (J(t) ω) × ω + τ − J̇(t) ω               (eqRotate plus the −J̇ω term the paper omits)

Frames: p, v in {I} (NED, z down); ω, τ, J in {B} (FRD); thrust ℑ acts along −z_B.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jaxquad import quaternion as quat

__all__ = ["PlantState", "Command", "translational_acceleration", "plant_derivative", "saturate"]


class PlantState(NamedTuple):
    """State of the rigid body.

    Attributes:
        pos: (3,) position in {I} [m].
        vel: (3,) velocity in {I} [m/s].
        quat: (4,) attitude, unit quaternion body to inertial [-].
        omega: (3,) angular velocity in {B} [rad/s].
    """

    pos: jnp.ndarray
    vel: jnp.ndarray
    quat: jnp.ndarray
    omega: jnp.ndarray


class Command(NamedTuple):
    """Actuator command.

    Attributes:
        thrust: () total thrust ℑ along −z_B [N].
        torque: (3,) body torque τ in {B} [N m].
    """

    thrust: jnp.ndarray
    torque: jnp.ndarray


def saturate(command: Command, max_thrust, max_torque) -> Command:
    """Clip thrust to [0, max_thrust] and each torque to ±max_torque (``inf`` disables a limit)."""
    return Command(
        thrust=jnp.clip(command.thrust, 0.0, max_thrust),
        torque=jnp.clip(command.torque, -max_torque, max_torque),
    )


def translational_acceleration(quat_body, thrust, mass, gravity):
    """``v̇ = g e3 − (ℑ/m) R(Q) e3`` (eq1, D1) in {I} [m/s²]; thrust ℑ [N], mass m [kg], g [m/s²]."""
    e3 = jnp.zeros((3,), quat_body.dtype).at[2].set(1.0)
    return gravity * e3 - (thrust / mass) * quat.thrust_direction(quat_body)


def plant_derivative(state: PlantState, command: Command, mass, inertia, inertia_rate, gravity):
    """Time derivative of the plant state (module docstring).

    Args:
        state: PlantState.
        command: Command applied to the plant.
        mass: () true mass m(t) [kg].
        inertia: (3,) true principal inertia diag J(t) in {B} [kg m²].
        inertia_rate: (3,) diag J̇(t) [kg m²/s].
        gravity: () g [m/s²].

    Returns:
        PlantState of derivatives ``(ṗ, v̇, Q̇, ω̇)``.
    """
    accel = translational_acceleration(state.quat, command.thrust, mass, gravity)
    momentum = inertia * state.omega
    omega_dot = (jnp.cross(momentum, state.omega) + command.torque - inertia_rate * state.omega) / inertia
    return PlantState(
        pos=state.vel,
        vel=accel,
        quat=quat.kinematics(state.quat, state.omega),
        omega=omega_dot,
    )
