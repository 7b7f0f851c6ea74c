"""Reference trajectories ``p_d(t)`` and ``ψ_d(t)``, with exact derivatives by ``jax.jvp``.

Every curve of the library is one member of a single family (a pytree of arrays, so references
batch and differentiate like any other parameter):

    p_d(t) = c + A ∘ sin(Ω t + Φ) + r t          (3,) in {I} (NED) [m]
    ψ_d(t) = ψ0 + ψ̇ t + a_ψ sin(ω_ψ t + φ_ψ)     yaw about e3 [rad]

The named constructors (setpoint, circle, helix, figure-8, Lissajous and the paper's curve) only
choose the coefficients. Derivatives ``p_d^(k)`` are nested ``jvp``s of ``p_d`` itself, in the
vocabulary of RotorPy (``x, x_dot, x_ddot, ...``), or in closed form:

    p_d^(k)(t) = A ∘ Ω^k ∘ sin(Ω t + Φ + kπ/2) + [k = 1] r,    k ≥ 1
    ψ_d'(t) = ψ̇ + a_ψ ω_ψ cos(ω_ψ t + φ_ψ),   ψ_d''(t) = −a_ψ ω_ψ² sin(ω_ψ t + φ_ψ)

``rebased(ref, t0)`` is the same curve on a clock that starts at t0: its value at τ is ``ref``'s at
t0 + τ. A float32 run evaluates the reference that way (``jaxquad.sim.time_loop``), so that the phase
``Ω τ + Φ'`` stays small and accurate instead of rounding ``Ω t`` at the resolution of a large t.
Sines and cosines are ``jaxquad.math.elementary``'s: vector polynomials in float32, the library's in
float64.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxquad.math import elementary
from jaxquad.math.vector import Vector3

__all__ = [
    "REFERENCE_KINDS",
    "Reference",
    "Yaw",
    "circle",
    "figure8",
    "helix",
    "lissajous",
    "paper_reference",
    "position",
    "position_derivatives",
    "rebased",
    "setpoint",
    "time_derivatives",
    "yaw",
    "yaw_derivatives",
]

REFERENCE_KINDS = ("setpoint", "circle", "helix", "figure8", "lissajous", "paper")


class Yaw(NamedTuple):
    """Yaw coefficients ``ψ_d(t) = ψ0 + ψ̇ t + a_ψ sin(ω_ψ t + φ_ψ)``, all () arrays.

    Attributes:
        initial: ψ0 [rad]; rate: ψ̇ [rad/s]; amplitude: a_ψ [rad]; frequency: ω_ψ [rad/s]; phase: φ_ψ [rad].
    """

    initial: jnp.ndarray
    rate: jnp.ndarray
    amplitude: jnp.ndarray
    frequency: jnp.ndarray
    phase: jnp.ndarray


class Reference(NamedTuple):
    """Coefficients of the reference family (module docstring); Vector3s in {I}.

    Attributes:
        center: offset c [m].
        amplitude: A [m].
        frequency: Ω [rad/s].
        phase: Φ [rad].
        velocity: constant drift r [m/s].
        yaw: Yaw.
    """

    center: Vector3
    amplitude: Vector3
    frequency: Vector3
    phase: Vector3
    velocity: Vector3
    yaw: Yaw


def position(ref: Reference, t) -> Vector3:
    """``p_d(t)`` in {I} [m]; t: () [s]."""
    return ref.center + ref.amplitude * (ref.frequency * t + ref.phase).map(elementary.sin) + ref.velocity * t


def yaw(ref: Reference, t):
    """``ψ_d(t)``; t: () [s] -> () [rad]."""
    c = ref.yaw
    return c.initial + c.rate * t + c.amplitude * elementary.sin(c.frequency * t + c.phase)


def position_derivatives(ref: Reference, t, order: int) -> list[Vector3]:
    """``[p_d(t), ṗ_d(t), …, p_d^(order)(t)]`` in closed form (module docstring); Vector3s in {I} [m/s^k]."""
    phase = ref.frequency * t + ref.phase
    sin, cos = phase.map(elementary.sin), phase.map(elementary.cos)
    cycle = (sin, cos, -sin, -cos)  # sin(θ + kπ/2)
    scale, derivatives = ref.amplitude, [position(ref, t)]
    for k in range(1, order + 1):
        scale = scale * ref.frequency
        term = scale * cycle[k % 4]
        derivatives.append(term + ref.velocity if k == 1 else term)
    return derivatives


def yaw_derivatives(ref: Reference, t) -> tuple:
    """``(ψ_d(t), ψ_d'(t), ψ_d''(t))`` in closed form (module docstring) [rad/s^k]."""
    c = ref.yaw
    phase = c.frequency * t + c.phase
    swing = c.amplitude * c.frequency
    sin, cos = elementary.sincos(phase)
    return yaw(ref, t), c.rate + swing * cos, -swing * c.frequency * sin


def rebased(ref: Reference, start) -> Reference:
    """The reference on a clock that starts at ``start`` () [s]: ``p_d`` and ``ψ_d`` of the result at τ are
    those of ``ref`` at ``start + τ``, with the phases reduced to [0, 2π):

        c' = c + r t0,   Φ' = (Ω t0 + Φ) mod 2π,   ψ0' = ψ0 + ψ̇ t0,   φ_ψ' = (ω_ψ t0 + φ_ψ) mod 2π
    """
    turn = jnp.asarray(2.0 * jnp.pi, start.dtype)
    advanced = lambda frequency, phase: jnp.mod(frequency * start + phase, turn)
    c = ref.yaw
    return ref._replace(
        center=ref.center + ref.velocity * start,
        phase=Vector3(*(advanced(w, phi) for w, phi in zip(ref.frequency, ref.phase, strict=True))),
        yaw=c._replace(initial=c.initial + c.rate * start, phase=advanced(c.frequency, c.phase)),
    )


def time_derivatives(fn, t, order):
    """``[f(t), f'(t), ..., f^(order)(t)]`` of a function of time, by nested ``jax.jvp``."""

    def derivs(time, n):
        if n == 0:
            return (fn(time),)
        primal, tangent = jax.jvp(lambda s: derivs(s, n - 1), (time,), (jnp.ones_like(time),))
        return primal + (tangent[-1],)

    return list(derivs(t, order))


def _make(
    dtype,
    center=(0.0, 0.0, 0.0),
    amplitude=(0.0, 0.0, 0.0),
    frequency=(0.0, 0.0, 0.0),
    phase=(0.0, 0.0, 0.0),
    velocity=(0.0, 0.0, 0.0),
    yaw_coeffs=(0.0, 0.0, 0.0, 0.0, 0.0),
):
    vec = lambda x: Vector3.from_array(jnp.asarray(x, dtype))
    return Reference(
        vec(center),
        vec(amplitude),
        vec(frequency),
        vec(phase),
        vec(velocity),
        Yaw(*(jnp.asarray(c, dtype) for c in yaw_coeffs)),
    )


def setpoint(point, yaw_coeffs=(0.0,) * 5, dtype=jnp.float64) -> Reference:
    """Hover at ``point`` (3 numbers) [m]; ``yaw_coeffs`` are the 5 numbers of ``Yaw``."""
    return _make(dtype, center=point, yaw_coeffs=yaw_coeffs)


def circle(center, radius, angular_rate, yaw_coeffs=(0.0,) * 5, dtype=jnp.float64) -> Reference:
    """Horizontal circle ``c + R[cos ωt, sin ωt, 0]`` of radius R [m] at ω [rad/s]."""
    return helix(center, radius, angular_rate, 0.0, yaw_coeffs, dtype)


def helix(center, radius, angular_rate, climb_rate, yaw_coeffs=(0.0,) * 5, dtype=jnp.float64) -> Reference:
    """Circle plus vertical drift ``climb_rate`` along +z (NED: negative climbs) [m/s]."""
    return _make(
        dtype,
        center=center,
        amplitude=(radius, radius, 0.0),
        frequency=(angular_rate, angular_rate, 0.0),
        phase=(jnp.pi / 2, 0.0, 0.0),
        velocity=(0.0, 0.0, climb_rate),
        yaw_coeffs=yaw_coeffs,
    )


def figure8(center, size, angular_rate, yaw_coeffs=(0.0,) * 5, dtype=jnp.float64) -> Reference:
    """Horizontal figure-8 ``c + [a sin ωt, b sin 2ωt, 0]``; size = (a, b) [m], ω [rad/s]."""
    return _make(
        dtype,
        center=center,
        amplitude=(size[0], size[1], 0.0),
        frequency=(angular_rate, 2.0 * angular_rate, 0.0),
        yaw_coeffs=yaw_coeffs,
    )


def lissajous(
    center, amplitude, frequency, phase=(0.0, 0.0, 0.0), yaw_coeffs=(0.0,) * 5, dtype=jnp.float64
) -> Reference:
    """General Lissajous curve ``c + A ∘ sin(Ω t + Φ)``."""
    return _make(dtype, center=center, amplitude=amplitude, frequency=frequency, phase=phase, yaw_coeffs=yaw_coeffs)


def paper_reference(dtype=jnp.float64) -> Reference:
    """Default scenario (docs/paper-deviations.md §5), yaw 0:
    ``p_d(t) = [3 sin 0.3t, 1.5 sin 0.6t, −3 − sin 0.15t]``."""
    return lissajous((0.0, 0.0, -3.0), (3.0, 1.5, -1.0), (0.3, 0.6, 0.15), dtype=dtype)
