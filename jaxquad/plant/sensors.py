"""Measurement errors: what the controller sees is the true state plus a Gaussian error per step.

At step k, with ``z ~ N(0, I)`` drawn from ``fold_in(key, k)`` (so a run is reproducible and
independent of batching):

    p̂ = p + σ_p z_p,   v̂ = v + σ_v z_v,   ω̂ = ω + σ_ω z_ω,   Q̂ = Q ⊗ normalize([1, ½ δ]),  δ = σ_θ z_θ

The attitude error is a rotation of the body frame by ``2 atan(‖δ‖/2) ≈ ‖δ‖`` about δ. The errors
are held over the step, through every RK stage, as a sensor sample would be. The plant, the
metrics and the divergence test use the true state. ``Plant.sensors = None`` (the default
scenario) means exact measurements.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxquad.math import quaternion as quat
from jaxquad.math.vector import Vector3
from jaxquad.plant.dynamics import PlantState

__all__ = ["Errors", "SensorNoise", "apply", "draw"]


class SensorNoise(NamedTuple):
    """Standard deviations per axis and the PRNG key of the measurement errors.

    Attributes:
        position: () σ_p [m]; velocity: () σ_v [m/s]; attitude: () σ_θ [rad]; rate: () σ_ω [rad/s].
        key: (2,) uint32 PRNG key.
    """

    position: jnp.ndarray
    velocity: jnp.ndarray
    attitude: jnp.ndarray
    rate: jnp.ndarray
    key: jnp.ndarray


class Errors(NamedTuple):
    """One step's measurement errors: position, velocity, rate (Vector3s) and attitude (Quaternion)."""

    position: Vector3
    velocity: Vector3
    attitude: quat.Quaternion
    rate: Vector3


def draw(noise: SensorNoise, step, dtype) -> Errors:
    """The errors of step ``step`` (an int32 index), from ``fold_in(noise.key, step)``."""
    z = jax.random.normal(jax.random.fold_in(noise.key, step), (12,), dtype)
    column = lambda i, sigma: Vector3(z[i], z[i + 1], z[i + 2]) * sigma
    delta = column(6, noise.attitude)
    one = jnp.ones((), dtype)
    return Errors(
        position=column(0, noise.position),
        velocity=column(3, noise.velocity),
        attitude=quat.normalize(quat.Quaternion.from_parts(one, 0.5 * delta)),
        rate=column(9, noise.rate),
    )


def apply(errors: Errors, x: PlantState) -> PlantState:
    """The measured state: ``x`` corrupted by ``errors`` (module docstring)."""
    return PlantState(
        pos=x.pos + errors.position,
        vel=x.vel + errors.velocity,
        quat=quat.multiply(x.quat, errors.attitude),
        omega=x.omega + errors.rate,
    )
