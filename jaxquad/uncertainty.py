"""Truth models for the unknown time-varying mass and inertia.

Each uncertain scalar parameter follows ``value(t) = nominal · factor(t)`` with

    factor(t) = 1 + a sin(ω t + φ)                          sinusoid
                  + Δ S((t − t_s) / t_r)                    step of size Δ at t_s, rise time t_r
                  + Σ_k b_k sin(ν_k t)                      smooth random walk

where ``S`` is the C¹ smoothstep ``3u² − 2u³`` on [0, 1] (a hard step when ``t_r = 0``). The random
walk is the Karhunen–Loève expansion of a Wiener process on [0, T] truncated at K terms:
``ν_k = (k − ½)π / T`` and ``b_k = σ √(2T) z_k / ((k − ½)π)`` with ``z_k ~ N(0, 1)``, so
``Var factor(t) ≈ σ² t`` for ``t ≤ T`` while every path is smooth. A constant parameter has all
amplitudes zero. One pytree covers every kind, so samples of any mix stack and vmap; only the
number of walk terms (K for a random walk, 0 otherwise) is part of the structure, so a run
without a walk pays nothing for it.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxquad.vector import Vector3

__all__ = [
    "Profile",
    "TruthModel",
    "constant_profile",
    "sinusoid_profile",
    "step_profile",
    "random_walk_profile",
    "per_axis",
    "factor",
    "true_parameters",
    "paper_truth",
    "nominal_truth",
    "WALK_TERMS",
]

WALK_TERMS = 16


class Profile(NamedTuple):
    """Relative variation of one scalar parameter (leaves of shape ``()``, ``(B,)`` when batched).

    Attributes:
        amplitude: () relative sinusoid amplitude ``a`` [-].
        frequency: () angular frequency ``ω`` [rad/s].
        phase: () phase ``φ`` [rad].
        step_time: () step time ``t_s`` [s].
        step_size: () relative step size ``Δ`` [-].
        step_rise: () rise time ``t_r`` [s]; 0 gives a hard step.
        walk_amplitude: (K,) random-walk coefficients ``b_k`` [-]; K = 0 without a walk.
        walk_frequency: (K,) random-walk frequencies ``ν_k`` [rad/s].
    """

    amplitude: jnp.ndarray
    frequency: jnp.ndarray
    phase: jnp.ndarray
    step_time: jnp.ndarray
    step_size: jnp.ndarray
    step_rise: jnp.ndarray
    walk_amplitude: jnp.ndarray
    walk_frequency: jnp.ndarray


class TruthModel(NamedTuple):
    """The plant's true mass and inertia as functions of time (unknown to the controller).

    Attributes:
        mass: Profile of m(t)/m0.
        inertia: Vector3 of Profiles, one per principal axis of {B}: J_ii(t)/J0_ii.
    """

    mass: Profile
    inertia: Vector3


def _profile(dtype, amplitude=0.0, frequency=0.0, phase=0.0, step_time=0.0, step_size=0.0, step_rise=0.0,
             walk_amplitude=None, walk_frequency=None):
    scalar = lambda value: jnp.asarray(value, dtype)  # noqa: E731
    no_walk = jnp.zeros((0,), dtype)
    return Profile(
        amplitude=scalar(amplitude),
        frequency=scalar(frequency),
        phase=scalar(phase),
        step_time=scalar(step_time),
        step_size=scalar(step_size),
        step_rise=scalar(step_rise),
        walk_amplitude=no_walk if walk_amplitude is None else walk_amplitude,
        walk_frequency=no_walk if walk_frequency is None else walk_frequency,
    )


def constant_profile(dtype=jnp.float64) -> Profile:
    """``factor(t) = 1``: the parameter equals its nominal value."""
    return _profile(dtype)


def sinusoid_profile(amplitude, frequency, phase=0.0, dtype=jnp.float64) -> Profile:
    """``factor(t) = 1 + a sin(ω t + φ)``; ``a`` [-], ``ω`` [rad/s], ``φ`` [rad]."""
    return _profile(dtype, amplitude=amplitude, frequency=frequency, phase=phase)


def step_profile(time, size, rise=0.0, dtype=jnp.float64) -> Profile:
    """``factor(t) = 1 + Δ S((t − t_s)/t_r)``: a change of ``Δ`` (relative) at ``t_s`` [s]."""
    return _profile(dtype, step_time=time, step_size=size, step_rise=rise)


def random_walk_profile(key, sigma, horizon, dtype=jnp.float64) -> Profile:
    """Smooth random walk with ``Var factor(t) ≈ σ² t`` on [0, horizon]; ``σ`` [1/√s], horizon [s]."""
    k = jnp.arange(1, WALK_TERMS + 1, dtype=dtype) - 0.5
    frequency = k * jnp.pi / jnp.asarray(horizon, dtype)
    z = jax.random.normal(key, (WALK_TERMS,), dtype)
    scale = jnp.asarray(sigma, dtype) * jnp.sqrt(2.0 * jnp.asarray(horizon, dtype))
    return _profile(dtype, walk_amplitude=scale * z / (k * jnp.pi), walk_frequency=frequency)


def per_axis(make, *values, dtype=jnp.float64) -> Vector3:
    """A Vector3 of Profiles ``make(value_1[i], ..., dtype=dtype)``, one per axis i; each value is a
    scalar (the same on every axis) or 3 of them."""
    columns = [jnp.broadcast_to(jnp.asarray(v, dtype), (3,)) for v in values]
    return Vector3(*(make(*(c[i] for c in columns), dtype=dtype) for i in range(3)))


def _smoothstep(t, start, rise):
    hard = rise <= 0.0
    u = jnp.clip((t - start) / jnp.where(hard, 1.0, rise), 0.0, 1.0)
    return jnp.where(hard, (t >= start).astype(t.dtype), u * u * (3.0 - 2.0 * u))


def factor(profile: Profile, t):
    """Relative value ``factor(t)`` of the module docstring; t: () [s] -> () [-]."""
    walk = jnp.sum(profile.walk_amplitude * jnp.sin(profile.walk_frequency * t), axis=-1)
    return (
        1.0
        + profile.amplitude * jnp.sin(profile.frequency * t + profile.phase)
        + profile.step_size * _smoothstep(t, profile.step_time, profile.step_rise)
        + walk
    )


def true_parameters(truth: TruthModel, nominal_mass, nominal_inertia, t):
    """True ``m(t)`` [kg], ``diag J(t)`` [kg m²] and ``diag J̇(t)`` [kg m²/s] (Vector3s) at time t [s].

    ``J̇`` is the exact time derivative, taken by ``jax.jvp`` of ``J(t)``.
    """
    mass = nominal_mass * factor(truth.mass, t)

    def inertia_of_time(time):
        return Vector3(*(j0 * factor(p, time) for j0, p in zip(nominal_inertia, truth.inertia)))

    inertia, inertia_rate = jax.jvp(inertia_of_time, (t,), (jnp.ones_like(t),))
    return mass, inertia, inertia_rate


def paper_truth(dtype=jnp.float64) -> TruthModel:
    """Default scenario: ``m = m0(1 + 0.2 sin 0.5t)``, ``J_ii = J0_ii(1 + 0.2 sin(0.7t + φ_i))``, φ = (0, 1, 2)."""
    return TruthModel(
        mass=sinusoid_profile(0.2, 0.5, 0.0, dtype=dtype),
        inertia=per_axis(sinusoid_profile, 0.2, 0.7, (0.0, 1.0, 2.0), dtype=dtype),
    )


def nominal_truth(dtype=jnp.float64) -> TruthModel:
    """No uncertainty: ``m(t) = m0`` and ``J(t) = J0``."""
    return TruthModel(mass=constant_profile(dtype), inertia=per_axis(constant_profile, dtype=dtype))
