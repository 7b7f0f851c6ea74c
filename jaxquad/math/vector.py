"""3-vectors as three arrays: the component form every hot path in jaxquad is written in.

A ``Vector3(x, y, z)`` holds one array per component, all of the same shape (``()`` for one
sample, ``(B,)`` under ``vmap``). Arithmetic is component-wise and mixes with scalars:

    a + b,  a − b,  a ∘ b = a * b,  a / b,  s * a,  −a,  dot(a, b) = Σ a_i b_i,  cross(a, b)

Why not a (3,) array: XLA fuses element-wise operations on same-shape operands into a few large
kernels, but ends a fusion at the slices, concatenations and small reductions that (3,)-array
code is made of. Written per component, a controller step is a handful of kernels for one sample
(the per-kernel overhead is what a scalar rollout pays for), and a batch is one vectorised loop
over B per kernel. ``from_array`` and ``stack`` convert at the edges (scenario input, logged
trajectories, metrics).

``Vector3`` is a NamedTuple, hence a pytree; its ``+`` and ``*`` are arithmetic, not tuple
concatenation and repetition. Apply element-wise functions with ``map`` (``jnp.sin(v)`` would
silently stack the components into an array).
"""

from __future__ import annotations

import operator
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxquad.math.smooth import safe_sqrt

__all__ = ["Vector3", "cross", "dot", "norm", "where"]


def _binary(op, a, b):
    if isinstance(b, Vector3):
        return Vector3(op(a.x, b.x), op(a.y, b.y), op(a.z, b.z))
    return Vector3(op(a.x, b), op(a.y, b), op(a.z, b))


def _reflected(op):
    return lambda a, b: op(b, a)


class Vector3(NamedTuple):
    """A 3-vector ``(x, y, z)`` of same-shape arrays; frame and unit are those of its use."""

    x: Any
    y: Any
    z: Any

    def __add__(self, other):
        return _binary(operator.add, self, other)

    def __radd__(self, other):
        return _binary(_reflected(operator.add), self, other)

    def __sub__(self, other):
        return _binary(operator.sub, self, other)

    def __rsub__(self, other):
        return _binary(_reflected(operator.sub), self, other)

    def __mul__(self, other):
        return _binary(operator.mul, self, other)

    def __rmul__(self, other):
        return _binary(_reflected(operator.mul), self, other)

    def __truediv__(self, other):
        return _binary(operator.truediv, self, other)

    def __rtruediv__(self, other):
        return _binary(_reflected(operator.truediv), self, other)

    def __neg__(self):
        return Vector3(-self.x, -self.y, -self.z)

    def map(self, fn) -> Vector3:
        """``Vector3(fn(x), fn(y), fn(z))`` for an element-wise ``fn``."""
        return Vector3(fn(self.x), fn(self.y), fn(self.z))

    def stack(self):
        """The components as one array, component axis last: shape ``S + (3,)``."""
        return jnp.stack([self.x, self.y, self.z], axis=-1)

    @classmethod
    def from_array(cls, array) -> Vector3:
        """Split an array whose last axis has length 3 (or a scalar, repeated) into components."""
        array = jnp.asarray(array)
        if array.ndim == 0:
            return cls(array, array, array)
        return cls(array[..., 0], array[..., 1], array[..., 2])

    @classmethod
    def full(cls, value, dtype) -> Vector3:
        """Every component ``value`` as a ``dtype`` array."""
        value = jnp.asarray(value, dtype)
        return cls(value, value, value)


def dot(a: Vector3, b: Vector3):
    """Inner product ``Σ a_i b_i``; the shape of a component."""
    return a.x * b.x + a.y * b.y + a.z * b.z


def cross(a: Vector3, b: Vector3) -> Vector3:
    """Cross product ``a × b``."""
    return Vector3(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x)


def norm(a: Vector3):
    """Euclidean norm ``‖a‖``, with a zero (not NaN) gradient at ``a = 0``."""
    return safe_sqrt(dot(a, a))


def where(condition, a, b):
    """``jnp.where`` on every leaf of two same-structure pytrees (vectors, states)."""
    return jax.tree.map(lambda u, v: jnp.where(condition, u, v), a, b)
