"""Conversions for tests: NumPy/JAX arrays with a last axis of 3 or 4 <-> the component form."""

import jax
import jax.numpy as jnp

from jaxquad.math.quaternion import Quaternion
from jaxquad.math.vector import Vector3


def components(array):
    """A float64 array as a Quaternion (last axis 4), a Vector3 (last axis 3) or itself (scalars)."""
    array = jnp.asarray(array, jnp.float64)
    if array.ndim and array.shape[-1] == 4:
        return Quaternion.from_array(array)
    if array.ndim and array.shape[-1] == 3:
        return Vector3.from_array(array)
    return array


def arrays(tree):
    """Every Vector3 / Quaternion in a pytree stacked into an array (component axis last)."""
    return jax.tree.map(
        lambda v: v.stack() if isinstance(v, (Vector3, Quaternion)) else v,
        tree,
        is_leaf=lambda v: isinstance(v, (Vector3, Quaternion)),
    )
