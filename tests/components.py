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


def interrupted_and_resumed(tune, problem, settings, store, at: int = 3):
    """The TuningResult of a ``tune.tune`` run that is killed during iteration ``at`` (its last
    checkpoint being an earlier iteration's) and then resumed from ``store``, and the iterations the
    resumed run did."""
    import pytest

    def interrupt(record):
        if record["iteration"] == at:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        tune.tune(problem, settings, checkpoints=store, progress=interrupt)
    iterations = []
    resumed = tune.tune(
        problem,
        settings,
        checkpoints=store,
        resume=True,
        progress=lambda record: iterations.append(record["iteration"]),
    )
    return resumed, iterations
