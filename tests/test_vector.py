"""The component form of 3-vectors: arithmetic, dot, cross and norm against NumPy."""

import operator

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from components import arrays, components

from jaxquad.math.vector import Vector3, cross, dot, norm, where

F64 = jnp.float64
RNG = np.random.RandomState(3)
A, B = RNG.standard_normal((50, 3)), RNG.standard_normal((50, 3)) + 2.0
S = RNG.uniform(0.5, 2.0, 50)


@pytest.mark.parametrize("op", [operator.add, operator.sub, operator.mul, operator.truediv])
def test_arithmetic_is_component_wise_and_mixes_with_scalars(op):
    a, b, s = components(A), components(B), jnp.asarray(S, F64)
    np.testing.assert_allclose(arrays(op(a, b)), op(A, B), rtol=1e-15)
    # A scalar array on either side, and a Python float, broadcast over the components.
    np.testing.assert_allclose(arrays(op(a, s)), op(A, S[:, None]), rtol=1e-15)
    np.testing.assert_allclose(arrays(op(s, a)), op(S[:, None], A), rtol=1e-15)
    np.testing.assert_allclose(arrays(op(2.0, a)), op(2.0, A), rtol=1e-15)
    assert isinstance(op(s, a), Vector3) and isinstance(op(a, 2), Vector3)
    np.testing.assert_array_equal(arrays(-a), -A)


def test_dot_cross_norm_match_numpy():
    a, b = components(A), components(B)
    np.testing.assert_allclose(dot(a, b), np.einsum("ni,ni->n", A, B), rtol=1e-14)
    np.testing.assert_allclose(arrays(cross(a, b)), np.cross(A, B), rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(norm(a), np.linalg.norm(A, axis=1), rtol=1e-15)
    grads = jax.vmap(jax.grad(lambda v: norm(Vector3.from_array(v))))(jnp.asarray(A, F64))
    np.testing.assert_allclose(grads, A / np.linalg.norm(A, axis=1, keepdims=True), rtol=1e-13)


def test_norm_is_safe_at_zero():
    zero = Vector3.full(0.0, F64)
    assert float(norm(zero)) == 0.0
    np.testing.assert_array_equal(arrays(jax.grad(norm)(zero)), np.zeros(3))
    hessian = jax.hessian(lambda v: norm(Vector3.from_array(v)))(jnp.zeros(3, F64))
    assert np.all(np.isfinite(hessian))


def test_conversions_and_where():
    a = components(A)
    np.testing.assert_array_equal(arrays(Vector3.from_array(jnp.asarray(A))), A)
    np.testing.assert_array_equal(arrays(Vector3.from_array(jnp.asarray(1.5, F64))), [1.5] * 3)
    np.testing.assert_array_equal(arrays(a.map(jnp.abs)), np.abs(A))
    pick = jnp.asarray(S > 1.0)
    np.testing.assert_array_equal(arrays(where(pick, a, -a)), np.where((S > 1.0)[:, None], A, -A))
    assert jax.tree.structure(a).num_leaves == 3
