"""Programs kept on disk (``app.exported``): a later run loads the traced program instead of tracing
the function, computes the same bits, and a file that cannot be read is traced afresh."""

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad.app import exported


def _counted(traces=None):
    """A new function (JAX keeps one trace per function object) counting its traces in ``traces``."""
    traces = [] if traces is None else traces

    def fun(x, state):
        traces.append(1)  # runs only when JAX traces fun
        return jnp.sin(x) * state[0] + state[1], [state[0] * 2.0]

    return fun, traces


def test_a_second_run_loads_the_program_without_tracing_and_computes_the_same_bits(tmp_path):
    x, state = jnp.linspace(0.0, 1.0, 7), [jnp.float64(1.5), jnp.arange(7.0)]
    fun, traces = _counted()
    first = exported.programs(tmp_path, "key")(fun, "f")(x, state)
    assert len(traces) == 1 and len(list(tmp_path.glob(f"*{exported.SUFFIX}"))) == 1
    again, traces_again = _counted()
    second = exported.programs(tmp_path, "key")(again, "f")(x, state)
    assert traces_again == []
    for a, b in zip(jax.tree.leaves(first), jax.tree.leaves(second)):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_allclose(
        np.asarray(first[0]), np.sin(np.linspace(0.0, 1.0, 7)) * 1.5 + np.arange(7.0), rtol=1e-15
    )


def test_another_key_shape_or_an_unreadable_file_traces_afresh(tmp_path):
    x, state = jnp.zeros(3), [jnp.float64(1.0), jnp.zeros(3)]
    fun, traces = _counted()
    exported.programs(tmp_path, "key")(fun, "f")(x, state)
    exported.programs(tmp_path, "other key")(_counted(traces)[0], "f")(x, state)
    exported.programs(tmp_path, "key")(_counted(traces)[0], "f")(jnp.zeros(4), [jnp.float64(1.0), jnp.zeros(4)])
    assert len(traces) == 3 and len(list(tmp_path.glob(f"*{exported.SUFFIX}"))) == 3
    for path in tmp_path.glob(f"*{exported.SUFFIX}"):
        path.write_bytes(b"not a program")
    again, traces_again = _counted()
    out = exported.programs(tmp_path, "key")(again, "f")(x, state)
    assert len(traces_again) == 1 and np.array_equal(np.asarray(out[0]), np.zeros(3))


def test_without_a_folder_it_is_jax_jit():
    fun, traces = _counted()
    jit = exported.programs(None, "key")(fun, "f")
    jit(jnp.zeros(2), [jnp.float64(1.0), jnp.zeros(2)])
    jit(jnp.ones(2), [jnp.float64(2.0), jnp.zeros(2)])
    assert len(traces) == 1
