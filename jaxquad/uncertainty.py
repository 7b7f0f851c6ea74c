"""Truth models for the unknown time-varying mass and inertia.

Each uncertain scalar parameter follows ``value(t) = nominal · factor(t)`` with

    factor(t) = 1 + a sin(ω t + φ)                          sinusoid
                  + Δ S((t − t_s) / t_r)                    step of size Δ at t_s, rise time t_r
                  + Σ_k b_k sin(ν_k t)                      smooth random walk

where ``S`` is the C¹ smoothstep ``3u² − 2u³`` on [0, 1] (a hard step when ``t_r = 0``). The random
walk is the Karhunen–Loève expansion of a Wiener process on [0, T] truncated at K terms:
``ν_k = (k − ½)π / T`` and ``b_k = σ √(2T) z_k / ((k − ½)π)`` with ``z_k ~ N(0, 1)``, so
``Var factor(t) ≈ σ² t`` for ``t ≤ T`` while every path is smooth. A constant parameter has all
amplitudes zero. One pytree covers every kind, so samples of any mix stack and vmap.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

__all__ = [
    "Profile",
    "TruthModel",
    "constant_profile",
    "sinusoid_profile",
    "step_profile",
    "random_walk_profile",
    "factor",
    "true_parameters",
    "paper_truth",
    "nominal_truth",
    "WALK_TERMS",
]

WALK_TERMS = 16


class Profile(NamedTuple):
    """Relative variation of one parameter, or of a (3,) vector of them (leading shape ``S``).

    Attributes:
        amplitude: S relative sinusoid amplitude ``a`` [-].
        frequency: S angular frequency ``ω`` [rad/s].
        phase: S phase ``φ`` [rad].
        step_time: S step time ``t_s`` [s].
        step_size: S relative step size ``Δ`` [-].
        step_rise: S rise time ``t_r`` [s]; 0 gives a hard step.
        walk_amplitude: S + (K,) random-walk coefficients ``b_k`` [-].
        walk_frequency: S + (K,) random-walk frequencies ``ν_k`` [rad/s].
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
        mass: Profile with scalar leaves (walk leaves (K,)).
        inertia: Profile with (3,) leaves, one per principal axis of {B} (walk leaves (3, K)).
    """

    mass: Profile
    inertia: Profile


def _profile(shape, dtype, amplitude=0.0, frequency=0.0, phase=0.0, step_time=0.0, step_size=0.0,
             step_rise=0.0, walk_amplitude=None, walk_frequency=None):
    full = lambda value: jnp.broadcast_to(jnp.asarray(value, dtype), shape)  # noqa: E731
    walk_shape = tuple(shape) + (WALK_TERMS,)
    return Profile(
        amplitude=full(amplitude),
        frequency=full(frequency),
        phase=full(phase),
        step_time=full(step_time),
        step_size=full(step_size),
        step_rise=full(step_rise),
        walk_amplitude=jnp.zeros(walk_shape, dtype) if walk_amplitude is None else walk_amplitude,
        walk_frequency=jnp.ones(walk_shape, dtype) if walk_frequency is None else walk_frequency,
    )


def constant_profile(shape=(), dtype=jnp.float64) -> Profile:
    """``factor(t) = 1``: the parameter equals its nominal value."""
    return _profile(shape, dtype)


def sinusoid_profile(amplitude, frequency, phase=0.0, shape=(), dtype=jnp.float64) -> Profile:
    """``factor(t) = 1 + a sin(ω t + φ)``; ``a`` [-], ``ω`` [rad/s], ``φ`` [rad]."""
    return _profile(shape, dtype, amplitude=amplitude, frequency=frequency, phase=phase)


def step_profile(time, size, rise=0.0, shape=(), dtype=jnp.float64) -> Profile:
    """``factor(t) = 1 + Δ S((t − t_s)/t_r)``: a change of ``Δ`` (relative) at ``t_s`` [s]."""
    return _profile(shape, dtype, step_time=time, step_size=size, step_rise=rise)


def random_walk_profile(key, sigma, horizon, shape=(), dtype=jnp.float64) -> Profile:
    """Smooth random walk with ``Var factor(t) ≈ σ² t`` on [0, horizon]; ``σ`` [1/√s], horizon [s]."""
    k = jnp.arange(1, WALK_TERMS + 1, dtype=dtype) - 0.5
    frequency = jnp.broadcast_to(k * jnp.pi / jnp.asarray(horizon, dtype), tuple(shape) + (WALK_TERMS,))
    z = jax.random.normal(key, tuple(shape) + (WALK_TERMS,), dtype)
    scale = jnp.asarray(sigma, dtype)[..., None] * jnp.sqrt(2.0 * jnp.asarray(horizon, dtype))
    return _profile(shape, dtype, walk_amplitude=scale * z / (k * jnp.pi), walk_frequency=frequency)


def _smoothstep(t, start, rise):
    hard = rise <= 0.0
    u = jnp.clip((t - start) / jnp.where(hard, 1.0, rise), 0.0, 1.0)
    return jnp.where(hard, (t >= start).astype(t.dtype), u * u * (3.0 - 2.0 * u))


def factor(profile: Profile, t):
    """Relative value ``factor(t)`` of the module docstring; t: () [s] -> the profile's leaf shape."""
    walk = jnp.sum(profile.walk_amplitude * jnp.sin(profile.walk_frequency * t), axis=-1)
    return (
        1.0
        + profile.amplitude * jnp.sin(profile.frequency * t + profile.phase)
        + profile.step_size * _smoothstep(t, profile.step_time, profile.step_rise)
        + walk
    )


def true_parameters(truth: TruthModel, nominal_mass, nominal_inertia, t):
    """True ``m(t)`` [kg], ``diag J(t)`` (3,) [kg m²] and ``diag J̇(t)`` (3,) [kg m²/s] at time t [s].

    ``J̇`` is the exact time derivative, taken by ``jax.jvp`` of ``J(t)``.
    """
    mass = nominal_mass * factor(truth.mass, t)
    inertia_of_time = lambda time: nominal_inertia * factor(truth.inertia, time)  # noqa: E731
    inertia, inertia_rate = jax.jvp(inertia_of_time, (t,), (jnp.ones_like(t),))
    return mass, inertia, inertia_rate


def paper_truth(dtype=jnp.float64) -> TruthModel:
    """Default scenario: ``m = m0(1 + 0.2 sin 0.5t)``, ``J_ii = J0_ii(1 + 0.2 sin(0.7t + φ_i))``, φ = (0, 1, 2)."""
    return TruthModel(
        mass=sinusoid_profile(0.2, 0.5, 0.0, dtype=dtype),
        inertia=sinusoid_profile(0.2, 0.7, jnp.array([0.0, 1.0, 2.0]), shape=(3,), dtype=dtype),
    )


def nominal_truth(dtype=jnp.float64) -> TruthModel:
    """No uncertainty: ``m(t) = m0`` and ``J(t) = J0``."""
    return TruthModel(mass=constant_profile((), dtype), inertia=constant_profile((3,), dtype))
