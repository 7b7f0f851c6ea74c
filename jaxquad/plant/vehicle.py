"""Vehicle parameters: the nominal model a controller knows, and the paper's vehicle."""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jaxquad.math.vector import Vector3

__all__ = ["Vehicle", "paper_vehicle"]


class Vehicle(NamedTuple):
    """Nominal rigid-body parameters and actuator limits (a pytree of arrays).

    Attributes:
        mass: () nominal mass ``m0`` [kg].
        inertia: Vector3, nominal principal inertia ``diag J0`` in {B} [kg m²].
        gravity: () gravitational acceleration ``g`` along ``+e3`` of the NED frame [m/s²].
        max_thrust: () upper thrust limit [N]; ``inf`` means none (the paper's vehicle).
        max_torque: Vector3, per-axis torque magnitude limit in {B} [N m]; ``inf`` means none.
    """

    mass: jnp.ndarray
    inertia: Vector3
    gravity: jnp.ndarray
    max_thrust: jnp.ndarray
    max_torque: Vector3


def paper_vehicle(dtype=jnp.float64) -> Vehicle:
    """The vehicle of the paper's simulations: m0 = 3.5 kg, J0 = diag(2, 2, 3.5) kg m², g = 9.8 m/s²."""
    return Vehicle(
        mass=jnp.asarray(3.5, dtype),
        inertia=Vector3.from_array(jnp.asarray([2.0, 2.0, 3.5], dtype)),
        gravity=jnp.asarray(9.8, dtype),
        max_thrust=jnp.asarray(jnp.inf, dtype),
        max_torque=Vector3.full(jnp.inf, dtype),
    )
