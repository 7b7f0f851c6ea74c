"""Scalar signals of time: the one family behind truth models and external disturbances.

A ``Signal`` is

    s(t) = c + a sin(ω t + φ)                       offset and sinusoid
             + Δ S((t − t_s) / t_r)                 step of size Δ at t_s, rise time t_r
             + Σ_k b_k sin(ν_k t + φ_k)             a finite spectral series
             + v_i + (v_{i+1} − v_i) S(u − i)      knots: u = (t − t_0)/h, i = ⌊u⌋, clipped to [0, N − 1]

where ``S`` is the C¹ smoothstep ``3u² − 2u³`` on [0, 1] (a hard step when ``t_r = 0``). The knots are
N values ``v_i`` at times ``t_0 + i h`` (``knots``), joined by smoothsteps: the path is C¹ (its slope is
0 at every knot, at most 1.5 |v_{i+1} − v_i| / h between), and each value between two knots is a
convex combination of theirs, so a box ``|v_i| ≤ b`` bounds the whole path exactly; before t_0 it holds
v_0, after the last knot v_{N−1}. They are what a worst-case search varies (``studies.worst_case``). The series
represents two random processes, drawn from a PRNG key:

* ``random_walk``: the Karhunen–Loève expansion of a Wiener process on [0, T], truncated at K
  terms: ``ν_k = (k − ½)π/T``, ``φ_k = 0``, ``b_k = σ √(2T) z_k / ((k − ½)π)``, ``z_k ~ N(0, 1)``,
  so ``Var s(t) ≈ σ² t`` for ``t ≤ T``.
* ``filtered_noise``: the spectral representation of first-order low-pass filtered white noise
  (the Dryden longitudinal gust spectrum, with correlation time τ = L/V), one-sided PSD
  ``Φ(ω) = σ² (2τ/π) / (1 + (τω)²)``: K log-spaced bands between 0.01/τ and 100/τ (98.7 % of
  the variance), ``b_k = √(2 Φ(ν_k) Δν_k)`` at the band's geometric centre ``ν_k``,
  ``φ_k ~ U(0, 2π)``, so ``Var s(t) ≈ 0.987 σ²`` at every t.

Every path is smooth, so an RK4 integrator keeps its order and gradients flow through. Leaves are
``()`` arrays (``(B,)`` when batched), the series ``(K,)`` and the knots ``(N,)``; K and N are 0
without a series or knots, so a signal without them costs nothing for them (and computes the bits it
computed before knots existed). One pytree covers every kind, so samples of any mix stack. The
sines are ``jaxquad.math.elementary.sin``: a vector polynomial in float32, the library's in float64.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxquad.math import elementary
from jaxquad.math.vector import Vector3

__all__ = [
    "NOISE_BAND",
    "NOISE_TERMS",
    "WALK_TERMS",
    "Signal",
    "constant",
    "filtered_noise",
    "knot_value",
    "knots",
    "per_axis",
    "random_walk",
    "silent",
    "sinusoid",
    "step",
    "value",
]

WALK_TERMS = 16
NOISE_TERMS = 32
NOISE_BAND = (1e-2, 1e2)  # band of filtered_noise, in units of 1/τ


class Signal(NamedTuple):
    """Coefficients of ``s(t)`` (module docstring); units those of the quantity it describes.

    Attributes:
        offset: () c.
        amplitude: () a.
        frequency: () ω [rad/s].
        phase: () φ [rad].
        step_time: () t_s [s].
        step_size: () Δ.
        step_rise: () t_r [s]; 0 gives a hard step.
        series_amplitude: (K,) b_k; K = 0 without a series.
        series_frequency: (K,) ν_k [rad/s].
        series_phase: (K,) φ_k [rad].
        knot_values: (N,) v_i; N = 0 without knots.
        knot_start: () t_0 [s], the time of the first knot.
        knot_spacing: () h [s] between knots (> 0 where N > 1).
    """

    offset: jnp.ndarray
    amplitude: jnp.ndarray
    frequency: jnp.ndarray
    phase: jnp.ndarray
    step_time: jnp.ndarray
    step_size: jnp.ndarray
    step_rise: jnp.ndarray
    series_amplitude: jnp.ndarray
    series_frequency: jnp.ndarray
    series_phase: jnp.ndarray
    knot_values: jnp.ndarray
    knot_start: jnp.ndarray
    knot_spacing: jnp.ndarray


def _signal(
    dtype,
    offset=0.0,
    amplitude=0.0,
    frequency=0.0,
    phase=0.0,
    step_time=0.0,
    step_size=0.0,
    step_rise=0.0,
    series=None,
    knotted=None,
) -> Signal:
    scalar = lambda v: jnp.asarray(v, dtype)
    empty = jnp.zeros((0,), dtype)
    b, nu, phi = (empty, empty, empty) if series is None else series
    v, t0, h = (empty, 0.0, 1.0) if knotted is None else knotted
    return Signal(
        scalar(offset),
        scalar(amplitude),
        scalar(frequency),
        scalar(phase),
        scalar(step_time),
        scalar(step_size),
        scalar(step_rise),
        b,
        nu,
        phi,
        jnp.asarray(v, dtype),
        scalar(t0),
        scalar(h),
    )


def constant(level=0.0, dtype=jnp.float64) -> Signal:
    """``s(t) = c``."""
    return _signal(dtype, offset=level)


def sinusoid(amplitude, frequency, phase=0.0, offset=0.0, dtype=jnp.float64) -> Signal:
    """``s(t) = c + a sin(ω t + φ)``; ω [rad/s], φ [rad]."""
    return _signal(dtype, offset=offset, amplitude=amplitude, frequency=frequency, phase=phase)


def step(time, size, rise=0.0, dtype=jnp.float64) -> Signal:
    """``s(t) = Δ S((t − t_s)/t_r)``: a change of Δ at t_s [s] over the rise time t_r [s]."""
    return _signal(dtype, step_time=time, step_size=size, step_rise=rise)


def random_walk(key, sigma, horizon, dtype=jnp.float64) -> Signal:
    """Smooth random walk with ``Var s(t) ≈ σ² t`` on [0, horizon]; σ [unit/√s], horizon [s]."""
    k = jnp.arange(1, WALK_TERMS + 1, dtype=dtype) - 0.5
    frequency = k * jnp.pi / jnp.asarray(horizon, dtype)
    z = jax.random.normal(key, (WALK_TERMS,), dtype)
    scale = jnp.asarray(sigma, dtype) * jnp.sqrt(2.0 * jnp.asarray(horizon, dtype))
    return _signal(dtype, series=(scale * z / (k * jnp.pi), frequency, jnp.zeros_like(frequency)))


def filtered_noise(key, sigma, correlation_time, dtype=jnp.float64) -> Signal:
    """First-order filtered (Dryden-spectrum) noise of standard deviation σ and correlation time τ [s]."""
    tau = jnp.asarray(correlation_time, dtype)
    low, high = NOISE_BAND
    edges = jnp.geomspace(low, high, NOISE_TERMS + 1, dtype=dtype) / tau
    frequency = jnp.sqrt(edges[:-1] * edges[1:])
    psd = jnp.asarray(sigma, dtype) ** 2 * (2.0 * tau / jnp.pi) / (1.0 + (tau * frequency) ** 2)
    amplitude = jnp.sqrt(2.0 * psd * (edges[1:] - edges[:-1]))
    phase = jax.random.uniform(key, (NOISE_TERMS,), dtype, 0.0, 2.0 * jnp.pi)
    return _signal(dtype, series=(amplitude, frequency, phase))


def knots(values, start, end, dtype=jnp.float64) -> Signal:
    """Knots ``values`` (N,) at N equally spaced times from ``start`` to ``end`` [s], smoothstep-joined
    (module docstring); N ≥ 2 and end > start, or N = 1 (a constant)."""
    values = jnp.asarray(values, dtype)
    count = values.shape[-1]
    spacing = (end - start) / (count - 1) if count > 1 else 1.0
    return _signal(dtype, knotted=(values, start, spacing))


def knot_value(values, start, spacing, t):
    """The knots' path at t (module docstring): values (N,), start and spacing () [s], t () [s] -> ()."""
    count = values.shape[-1]
    if count == 1:
        return values[0]
    u = jnp.clip((t - start) / spacing, 0.0, count - 1.0)
    i = jnp.clip(jnp.floor(u), 0.0, count - 2.0)
    s = u - i
    i = i.astype(jnp.int32)
    low, high = values[i], values[i + 1]
    return low + (high - low) * (s * s * (3.0 - 2.0 * s))


def silent(signal: Signal) -> Signal:
    """``signal`` with every term's size 0 (c, a, Δ, b_k and v_i): s(t) = 0 exactly, with the same
    leaves' shapes, so that it stacks with ``signal`` (its times, rates and spacing kept finite)."""
    zero = jnp.zeros_like
    return signal._replace(
        offset=zero(signal.offset),
        amplitude=zero(signal.amplitude),
        step_size=zero(signal.step_size),
        series_amplitude=zero(signal.series_amplitude),
        knot_values=zero(signal.knot_values),
    )


def per_axis(make, *values, dtype=jnp.float64) -> Vector3:
    """A Vector3 of Signals ``make(value_1[i], ..., dtype=dtype)``, one per axis i; each value is a
    scalar (the same on every axis) or 3 of them."""
    columns = [jnp.broadcast_to(jnp.asarray(v, dtype), (3,)) for v in values]
    return Vector3(*(make(*(c[i] for c in columns), dtype=dtype) for i in range(3)))


def _smoothstep(t, start, rise):
    hard = rise <= 0.0
    u = jnp.clip((t - start) / jnp.where(hard, 1.0, rise), 0.0, 1.0)
    return jnp.where(hard, (t >= start).astype(t.dtype), u * u * (3.0 - 2.0 * u))


def value(signal: Signal, t):
    """``s(t)`` of the module docstring; t: () [s] -> ()."""
    series = jnp.sum(
        signal.series_amplitude * elementary.sin(signal.series_frequency * t + signal.series_phase), axis=-1
    )
    total = (
        signal.offset
        + signal.amplitude * elementary.sin(signal.frequency * t + signal.phase)
        + signal.step_size * _smoothstep(t, signal.step_time, signal.step_rise)
        + series
    )
    if signal.knot_values.shape[-1] == 0:  # static: a signal without knots computes nothing for them
        return total
    return total + knot_value(signal.knot_values, signal.knot_start, signal.knot_spacing, t)
