"""The fractional power, sine, cosine and atan2 of the time loop as vector code below float64.

XLA:CPU emits ``pow``, ``sin``, ``cos`` and ``atan2`` as calls into the C library, one element at a
time (``powf``, ``sinf``, ``cosf``, ``atan2f``), while ``exp``, ``log``, rounding and arithmetic become
vector code, so that a batched rollout evaluates them lane by lane (their share of its time:
``docs/performance.md``). In float32 this module computes them from vector operations:

* ``power(x, c) = exp(c log x)`` for ``x > 0``: relative error at most
  ``(2 + |c log x|) · POWER_REL_ERROR_FLOAT32``, ``POWER_REL_ERROR_FLOAT32 = 2⁻²²``.
* ``sincos(x)``: Cody–Waite reduction ``r = x − j π/2`` (``j`` the nearest integer to ``2x/π``, π/2
  split in three parts, the first exact in 8 bits) and the minimax polynomials of degree 7 (sine)
  and 8 (cosine) on ``|r| ≤ π/4``, recombined by the quadrant ``j mod 4``: absolute error at most
  ``SINCOS_ABS_ERROR_FLOAT32 = 2⁻²³`` (the C library's ``sinf``: 2⁻²⁵) for
  ``|x| ≤ SINCOS_RANGE_FLOAT32 = 10⁶``, where a float32 phase itself is rounded by up to 0.03 rad.
* ``atan2(y, x)``: the ratio ``z`` of the smaller to the larger of ``|x|, |y|`` in [0, 1], reduced to
  ``|t| ≤ tan(π/8)`` by ``atan z = π/4 + atan((z − 1)/(z + 1))``, a minimax polynomial of degree 9 in
  ``t``, and the octant restored from the arguments' sign bits, not comparisons (signed zeros and
  subnormals, which XLA:CPU flushes to zero, take IEEE's quadrant): absolute error at most
  ``ATAN2_ABS_ERROR_FLOAT32 = 5 · 2⁻²⁴`` (the C library's ``atan2f``: 4.2 · 2⁻²⁴, mostly the rounding
  of results near π).

``tests/test_elementary.py`` measures each bound against float64. In float64 (and in any dtype but
float32) the functions are ``x ** c``, ``sin``, ``cos`` and ``arctan2``: full accuracy, bit for bit
the library's. The power's derivatives are those of ``exp(c log x)``. Sine, cosine and atan2
differentiate by their own rules (``cos x``, ``−sin x``, ``(x dy − y dx)/(x² + y²)``) evaluated with
these functions, so that nested jvps (the plant's J̇(t), the reference's derivatives in the nested-jvp
feed-forward) cost what the library's do rather than differentiating the polynomials term by term.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

__all__ = [
    "ATAN2_ABS_ERROR_FLOAT32",
    "POWER_REL_ERROR_FLOAT32",
    "SINCOS_ABS_ERROR_FLOAT32",
    "SINCOS_RANGE_FLOAT32",
    "atan2",
    "cos",
    "power",
    "sin",
    "sincos",
]

POWER_REL_ERROR_FLOAT32 = 2.0**-22  # power(x, c) in float32: relative error ≤ (2 + |c log x|) · this
SINCOS_ABS_ERROR_FLOAT32 = 2.0**-23  # sincos(x) in float32, |x| ≤ SINCOS_RANGE_FLOAT32
SINCOS_RANGE_FLOAT32 = 1e6  # [rad]
ATAN2_ABS_ERROR_FLOAT32 = 5 * 2.0**-24  # atan2(y, x) in float32 [rad]

# π/2 = _HALF_PI[0] + _HALF_PI[1] + _HALF_PI[2]; the first holds 8 significant bits, so j · _HALF_PI[0]
# is exact in float32 for |j| < 2¹⁶.
_HALF_PI = (1.5703125, 4.837512969970703125e-4, 7.54978995489188216e-8)
# Minimax coefficients on |r| ≤ π/4: sin r ≈ r + r³ (S0 + r² (S1 + r² S2)),
# cos r ≈ 1 − r²/2 + r⁴ (C0 + r² (C1 + r² C2)).
_SIN = (-1.6666654611e-1, 8.3321608736e-3, -1.9515295891e-4)
_COS = (4.166664568298827e-2, -1.388731625493765e-3, 2.443315711809948e-5)
# On |t| ≤ tan(π/8): atan t ≈ t + t³ (A0 + t² (A1 + t² (A2 + t² A3))).
_ATAN = (-3.33329491539e-1, 1.99777106478e-1, -1.38776856032e-1, 8.05374449538e-2)
_TAN_EIGHTH_PI = math.tan(math.pi / 8)


def _vectorised(x) -> bool:
    return jnp.result_type(x) == jnp.float32


def power(x, c):
    """``x^c`` for ``x > 0`` (any shape, ``c`` broadcasting against it): ``exp(c log x)`` in float32,
    ``x ** c`` otherwise."""
    if not _vectorised(x):
        return x**c
    return jnp.exp(c * jnp.log(x))


def sincos(x):
    """``(sin x, cos x)`` of ``x`` [rad] (any shape): the polynomials of the module docstring in float32,
    the library's ``sin`` and ``cos`` otherwise."""
    if not _vectorised(x):
        return jnp.sin(x), jnp.cos(x)
    return _sincos_polynomial(x)


@jax.custom_jvp
def _sincos_polynomial(x):
    turns = jnp.round(x * (2.0 / math.pi))
    r = ((x - turns * _HALF_PI[0]) - turns * _HALF_PI[1]) - turns * _HALF_PI[2]  # |r| ≤ π/4
    r2 = r * r
    sin_r = r + r * r2 * (_SIN[0] + r2 * (_SIN[1] + r2 * _SIN[2]))
    cos_r = 1.0 - 0.5 * r2 + r2 * r2 * (_COS[0] + r2 * (_COS[1] + r2 * _COS[2]))
    quadrant = turns.astype(jnp.int32) & 3  # x = r + quadrant · π/2 (mod 2π)
    swap = (quadrant & 1) == 1
    sin_x = jnp.where(swap, cos_r, sin_r)
    cos_x = jnp.where(swap, sin_r, cos_r)
    return jnp.where(quadrant >= 2, -sin_x, sin_x), jnp.where((quadrant == 1) | (quadrant == 2), -cos_x, cos_x)


@_sincos_polynomial.defjvp
def _sincos_tangent(primals, tangents):
    (x,), (dx,) = primals, tangents
    sin_x, cos_x = _sincos_polynomial(x)
    return (sin_x, cos_x), (cos_x * dx, -sin_x * dx)


def sin(x):
    """``sin x`` [rad -> -] by ``sincos``."""
    return sincos(x)[0]


def cos(x):
    """``cos x`` [rad -> -] by ``sincos``."""
    return sincos(x)[1]


def atan2(y, x):
    """The angle of ``(x, y)`` in ``[−π, π]`` [rad] (same-shape arrays): the polynomial of the module
    docstring in float32, the library's ``arctan2`` otherwise."""
    if not _vectorised(y):
        return jnp.arctan2(y, x)
    return _atan2_polynomial(y, x)


@jax.custom_jvp
def _atan2_polynomial(y, x):
    ax, ay = jnp.abs(x), jnp.abs(y)
    larger = jnp.maximum(ax, ay)
    ratio = jnp.minimum(ax, ay) / jnp.where(larger > 0.0, larger, 1.0)  # in [0, 1]
    shifted = ratio > _TAN_EIGHTH_PI  # atan z = π/4 + atan((z − 1)/(z + 1))
    t = jnp.where(shifted, (ratio - 1.0) / (ratio + 1.0), ratio)
    t2 = t * t
    octant = t + t * t2 * (_ATAN[0] + t2 * (_ATAN[1] + t2 * (_ATAN[2] + t2 * _ATAN[3])))
    first = jnp.where(shifted, octant + 0.25 * math.pi, octant)  # atan of the ratio, in [0, π/4]
    first = jnp.where(ay > ax, 0.5 * math.pi - first, first)
    # the quadrant from the sign bits (module docstring)
    half = jnp.where(jnp.signbit(x), math.pi - first, first)
    return jnp.where(jnp.signbit(y), -half, half)


@_atan2_polynomial.defjvp
def _atan2_tangent(primals, tangents):
    (y, x), (dy, dx) = primals, tangents
    squared = x * x + y * y
    return _atan2_polynomial(y, x), (x * dy - y * dx) / jnp.where(squared > 0.0, squared, 1.0)
