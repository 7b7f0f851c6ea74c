"""Gradient-safe element-wise functions: square root, fractional powers and switching surrogates.

Every function here is finite, with finite derivatives, at the points where its textbook form is
singular (``√0``, ``0^(c−1)``, ``sign(0)``). The pattern is the double ``where``: the unsafe
branch is fed a harmless argument wherever it is not selected, so neither the value nor the
gradient of the discarded branch can be NaN.
"""

from __future__ import annotations

import jax.numpy as jnp

from jaxquad.math import elementary

__all__ = ["SWITCHING_KINDS", "fractional_power", "safe_sqrt", "soft_cap", "switch"]

SWITCHING_KINDS = ("boundary_layer", "tanh", "sign")


def safe_sqrt(x):
    """``√x`` for ``x ≥ 0`` with derivative 0 (not ∞) at ``x = 0``; any shape."""
    positive = x > 0.0
    return jnp.where(positive, jnp.sqrt(jnp.where(positive, x, 1.0)), 0.0)


def soft_cap(x, cap, width):
    """A C² upper limit: ``x`` for ``x ≤ a = cap − width``, ``a + width · tanh((x − a)/width)`` above.

    Increasing, below ``cap`` everywhere and equal to ``x`` (bit for bit) outside the band; tanh's
    value, slope and curvature at 0 are those of the identity (0, 1, 0), so the value and its first two
    derivatives are continuous at ``a`` (the third jumps, by −2/width²). Any shape; ``cap`` and
    ``width > 0`` broadcast against ``x``.
    """
    onset = cap - width
    above = x > onset
    return jnp.where(above, onset + width * jnp.tanh((jnp.where(above, x, onset) - onset) / width), x)


def fractional_power(x, power, eps, patch="c1"):
    """The fractional surface map ``ϱ(x)`` and its derivative ``ϱ'(x)``, element-wise.

    Outside the threshold (``|x| > ε``), eq32/33: ``ϱ(x) = sign(x)|x|^c`` and ``ϱ'(x) = c|x|^(c−1)``
    (powers by ``elementary.power``: ``exp(c log x)`` in float32).
    Inside (``|x| ≤ ε``), with ``patch``:

    * ``"c1"`` (D19, default): ``ϱ = r1 x + r2 sign(x) x²`` with ``r1 = (2−c) ε^(c−1)``,
      ``r2 = (c−1) ε^(c−2)``, so ``ϱ`` and ``ϱ'`` are continuous at ``|x| = ε``;
      ``ϱ' = r1 + 2 r2 |x|``.
    * ``"paper"`` (eq33 as printed): ``ϱ = x``, ``ϱ' = 1``; ``ϱ`` jumps at ``|x| = ε``.

    Args:
        x: array, one component of the attitude error vector part ``q̃`` [-].
        power: scalar ``c = c1/c2`` in (0, 1).
        eps: scalar threshold ``ε > 0``.
        patch: ``"c1"`` or ``"paper"`` (static).

    Returns:
        ``(ϱ(x), ϱ'(x))``, each the shape of ``x``.
    """
    magnitude = jnp.abs(x)
    outside = magnitude > eps
    safe_mag = jnp.where(outside, magnitude, 1.0)  # |x|^(c-1) is evaluated only where |x| > ε
    magnitude_power = elementary.power(safe_mag, power)  # one power for both: |x|^(c−1) = |x|^c / |x|
    rho_out = jnp.sign(x) * magnitude_power
    drho_out = power * magnitude_power / safe_mag
    if patch == "c1":
        r1 = (2.0 - power) * elementary.power(eps, power - 1.0)
        r2 = (power - 1.0) * elementary.power(eps, power - 2.0)
        rho_in = r1 * x + r2 * x * magnitude
        drho_in = r1 + 2.0 * r2 * magnitude
    elif patch == "paper":
        rho_in = x
        drho_in = jnp.ones_like(x)
    else:
        raise ValueError(f"patch = {patch!r}: accepted values are 'c1', 'paper'")
    return jnp.where(outside, rho_out, rho_in), jnp.where(outside, drho_out, drho_in)


def switch(s, kind, width):
    """Switching function ``sw(s)`` of the sliding-mode law, element-wise.

    * ``"sign"``: ``sign(s)``, the paper's law (zero derivative everywhere, so gradients ignore it).
    * ``"boundary_layer"``: ``clip(s/φ, −1, 1)`` (default; equals sign outside ``|s| < φ``).
    * ``"tanh"``: ``tanh(s/φ)``, smooth everywhere.

    Args:
        s: array, one component of the sliding variable ``s̄`` [rad/s].
        kind: one of ``SWITCHING_KINDS`` (static).
        width: scalar boundary-layer width ``φ > 0`` [rad/s].
    """
    if kind == "sign":
        return jnp.sign(s)
    if kind == "boundary_layer":
        return jnp.clip(s / width, -1.0, 1.0)
    if kind == "tanh":
        return jnp.tanh(s / width)
    raise ValueError(f"switching = {kind!r}: accepted values are {', '.join(SWITCHING_KINDS)}")
