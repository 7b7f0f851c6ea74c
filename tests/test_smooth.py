"""Gradient-safe elementary functions: values against NumPy, finite gradients at the singular points,
and continuity of the fractional power's patch."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.test_util import check_grads

from jaxquad.math.smooth import SWITCHING_KINDS, fractional_power, safe_sqrt, switch

F64 = jnp.float64
RNG = np.random.RandomState(7)
# (c, ε): the paper's c1/c2 = 3/5 with ε = 0.01, and a second pair.
POWERS = [(0.6, 0.01), (0.3, 0.1)]


def _finite(tree):
    return all(bool(jnp.all(jnp.isfinite(leaf))) for leaf in jax.tree.leaves(tree))


# --- square roots ------------------------------------------------------------------------


def test_safe_sqrt_values_and_gradients():
    u = RNG.uniform(1e-6, 10.0, 50)
    np.testing.assert_allclose(np.asarray(safe_sqrt(jnp.asarray(u, F64))), np.sqrt(u), rtol=1e-15)
    np.testing.assert_allclose(
        np.asarray(jax.vmap(jax.grad(safe_sqrt))(jnp.asarray(u, F64))), 0.5 / np.sqrt(u), rtol=1e-14
    )


def test_safe_sqrt_at_zero():
    zero = jnp.asarray(0.0, F64)
    assert float(safe_sqrt(zero)) == 0.0
    assert float(jax.grad(safe_sqrt)(zero)) == 0.0
    # The textbook form is infinite there; the safe one stays finite to second order.
    assert not _finite(jax.grad(jnp.sqrt)(zero))
    assert _finite(jax.jit(jax.hessian(safe_sqrt))(zero))


# --- fractional power ----------------------------------------------------------------------


def _rho(x, power, eps, patch="c1"):
    value, slope = fractional_power(jnp.asarray(x, F64), power, eps, patch)
    return np.asarray(value), np.asarray(slope)


@pytest.mark.parametrize("power, eps", POWERS)
def test_fractional_power_outside_is_signed_power(power, eps):
    x = np.concatenate([-np.geomspace(eps * 1.001, 1.0, 40), np.geomspace(eps * 1.001, 1.0, 40)])
    value, slope = _rho(x, power, eps)
    np.testing.assert_allclose(value, np.sign(x) * np.abs(x) ** power, rtol=1e-14)
    np.testing.assert_allclose(slope, power * np.abs(x) ** (power - 1.0), rtol=1e-14)


@pytest.mark.parametrize("power, eps", POWERS)
def test_c1_patch_matches_value_and_slope_at_eps(power, eps):
    """At |x| = ε (inside branch) the patch equals ε^c and c ε^(c−1), the outer formulas."""
    value, slope = _rho(np.array([eps, -eps]), power, eps)
    np.testing.assert_allclose(value, [eps**power, -(eps**power)], rtol=1e-13)
    np.testing.assert_allclose(slope, [power * eps ** (power - 1.0)] * 2, rtol=1e-13)


@pytest.mark.parametrize("power, eps", POWERS)
def test_c1_patch_is_continuous_with_continuous_slope(power, eps):
    """One-sided limits at x = ±ε: the jumps vanish like the gap 2εδ (Lipschitz bounds)."""
    max_slope = max(power * eps ** (power - 1.0), (2.0 - power) * eps ** (power - 1.0))  # |ϱ'| ≤ r1 near ε
    max_curvature = 2.0 * (1.0 - power) * eps ** (power - 2.0)  # |ϱ''| ≤ 2|r2| on both sides near ε
    for side in (1.0, -1.0):
        for delta in (1e-4, 1e-6, 1e-8):
            gap = 2.0 * eps * delta
            value, slope = _rho(side * eps * np.array([1.0 + delta, 1.0 - delta]), power, eps)
            assert abs(value[0] - value[1]) <= 1.01 * max_slope * gap + 1e-15
            assert abs(slope[0] - slope[1]) <= 1.01 * max_curvature * gap + 1e-12


@pytest.mark.parametrize("power, eps", POWERS)
def test_paper_patch_jumps_at_eps(power, eps):
    inside = np.linspace(-eps, eps, 21)
    value, slope = _rho(inside, power, eps, "paper")
    np.testing.assert_array_equal(value, inside)
    np.testing.assert_array_equal(slope, np.ones_like(inside))
    for delta in (1e-6, 1e-10):
        value, _ = _rho(eps * np.array([1.0 + delta, 1.0 - delta]), power, eps, "paper")
        np.testing.assert_allclose(value[0] - value[1], eps**power - eps, rtol=1e-4)


@pytest.mark.parametrize("patch", ["c1", "paper"])
@pytest.mark.parametrize("power, eps", POWERS)
def test_slope_is_the_derivative_of_the_value(patch, power, eps):
    """The returned ϱ' equals d ϱ/dx by AD, inside and outside ε (and at 0)."""
    x = np.concatenate(
        [np.linspace(-0.95 * eps, 0.95 * eps, 39), np.linspace(1.05 * eps, 1.0, 20), -np.linspace(1.05 * eps, 1.0, 20)]
    )
    grad = jax.vmap(jax.grad(lambda x: fractional_power(x, power, eps, patch)[0]))(jnp.asarray(x, F64))
    _, slope = _rho(x, power, eps, patch)
    np.testing.assert_allclose(np.asarray(grad), slope, rtol=1e-13, atol=1e-13)
    if patch == "c1":  # and the slope's formula, r1 + 2 r2 |x| inside
        r1, r2 = (2.0 - power) * eps ** (power - 1.0), (power - 1.0) * eps ** (power - 2.0)
        inner = np.abs(x) <= eps
        np.testing.assert_allclose(slope[inner], r1 + 2.0 * r2 * np.abs(x[inner]), rtol=1e-13)


@pytest.mark.parametrize("patch", ["c1", "paper"])
@pytest.mark.parametrize("power, eps", POWERS)
def test_fractional_power_is_odd(patch, power, eps):
    x = np.concatenate([np.linspace(0.0, 2.0 * eps, 41), RNG.uniform(0.0, 1.0, 20)])
    value, slope = _rho(x, power, eps, patch)
    value_neg, slope_neg = _rho(-x, power, eps, patch)
    np.testing.assert_array_equal(value_neg, -value)
    np.testing.assert_array_equal(slope_neg, slope)


@pytest.mark.parametrize("patch", ["c1", "paper"])
def test_fractional_power_is_finite_at_zero(patch):
    """Value, slope and their derivatives in x, c and ε are finite at x = 0 (|x|^(c−1) = ∞ there)."""
    x, power, eps = jnp.zeros(3, F64), jnp.asarray(0.6, F64), jnp.asarray(0.01, F64)
    value, slope = fractional_power(x, power, eps, patch)
    np.testing.assert_array_equal(np.asarray(value), np.zeros(3))
    assert _finite(slope)
    jac = jax.jit(jax.jacobian(lambda x, c, e: fractional_power(x, c, e, patch), argnums=(0, 1, 2)))
    assert _finite(jac(x, power, eps))
    assert _finite(jax.jit(jax.hessian(lambda x: jnp.sum(fractional_power(x, power, eps, patch)[0])))(x))


def test_fractional_power_rejects_unknown_patch():
    with pytest.raises(ValueError, match="patch"):
        fractional_power(jnp.zeros(3, F64), 0.6, 0.01, "c2")


@pytest.mark.parametrize("patch", ["c1", "paper"])
def test_fractional_power_gradients_away_from_kinks(patch):
    """AD against finite differences in x, c and ε, at |x| well inside and well outside ε = 0.01."""
    x = jnp.asarray([0.003, -0.006, 0.008, 0.05, -0.3, 0.9], F64)
    check_grads(
        lambda x, c, e: fractional_power(x, c, e, patch),
        (x, jnp.asarray(0.6, F64), jnp.asarray(0.01, F64)),
        order=2,
        modes=("fwd", "rev"),
        eps=1e-6,
    )


# --- switching ------------------------------------------------------------------------------


def test_switch_values():
    phi = 0.05
    s = np.concatenate([np.linspace(-0.2, 0.2, 81), [0.0, phi, -phi]])
    js = jnp.asarray(s, F64)
    np.testing.assert_array_equal(np.asarray(switch(js, "sign", phi)), np.sign(s))
    np.testing.assert_allclose(np.asarray(switch(js, "boundary_layer", phi)), np.clip(s / phi, -1.0, 1.0), rtol=1e-15)
    np.testing.assert_allclose(np.asarray(switch(js, "tanh", phi)), np.tanh(s / phi), rtol=1e-15)
    for kind in SWITCHING_KINDS:  # every listed kind is a law of its own; any other is refused by name
        assert np.all(np.abs(np.asarray(switch(js, kind, phi))) <= 1.0)
    with pytest.raises(ValueError, match=r"^switching = 'sat': accepted values are "):
        switch(js, "sat", phi)


def test_boundary_layer_equals_sign_outside_the_layer():
    phi = 0.05
    s = np.concatenate([np.geomspace(phi, 100.0, 30), -np.geomspace(phi, 100.0, 30)])
    js = jnp.asarray(s, F64)
    np.testing.assert_array_equal(np.asarray(switch(js, "boundary_layer", phi)), np.asarray(switch(js, "sign", phi)))
    inside = jnp.asarray(np.linspace(-0.99 * phi, 0.99 * phi, 21), F64)
    assert np.all(np.abs(np.asarray(switch(inside, "boundary_layer", phi))) < 1.0)


def test_switch_rejects_unknown_kind():
    with pytest.raises(ValueError, match="switching"):
        switch(jnp.zeros(3, F64), "sat", 0.05)


def test_tanh_switch_gradients():
    s = jnp.asarray([-0.2, -0.01, 0.0, 0.03, 0.5], F64)
    check_grads(lambda s, w: switch(s, "tanh", w), (s, jnp.asarray(0.05, F64)), order=2, modes=("fwd", "rev"), eps=1e-6)
