"""Test configuration: float64 and strict dtype promotion everywhere, and shared fixtures."""

import jax
import pytest

from jaxquad.sim import xla_flags

xla_flags.configure()  # before the first computation, as the CLI does; notebook kernels inherit it
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")


@pytest.fixture(scope="session")
def paper_setup():
    """The built-in paper scenario as float64 pytrees (scenario.Setup)."""
    from jaxquad.config import scenario

    return scenario.build(scenario.load(), jax.numpy.float64)
