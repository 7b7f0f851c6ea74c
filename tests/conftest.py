"""Test configuration: the XLA:CPU flags of the CLI, a compilation cache shared by the test processes,
float64 and strict dtype promotion everywhere, and shared fixtures."""

import os
import tempfile
from pathlib import Path

import jax
import pytest
from hypothesis import settings

from jaxquad.sim import xla_flags

# Before the first computation, as the CLI does; notebook kernels and CLI subprocesses inherit both.
xla_flags.configure()
# One persistent compilation cache for the xdist workers, the notebook kernels and the CLI subprocesses,
# which compile many of the same programs (its key holds the program, the XLA flags and the versions).
os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", str(Path(__file__).resolve().parents[1] / "build" / "jax-cache"))
jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_dtype_promotion", "strict")
# Property-based tests (tests/test_fuzz_schema.py): a fixed, derandomized set of examples in CI; the
# long run (HYPOTHESIS_PROFILE=long) draws 10 000 at random. No example database is written.
settings.register_profile("ci", max_examples=300, derandomize=True, database=None)
settings.register_profile("long", max_examples=10_000, database=None, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


# The modules (or classes) that take minutes, started first so that the two workers of pytest-xdist's
# loadscope distribution, which hands out scopes in collection order, finish together.
FIRST = ("test_montecarlo.py", "test_stored_metrics.py", "test_notebooks.py", "test_gradients.py")


def pytest_collection_modifyitems(items):
    rank = {name: i for i, name in enumerate(FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(FIRST)))


@pytest.fixture(scope="session")
def paper_setup():
    """The built-in paper scenario as float64 pytrees (scenario.Setup)."""
    from jaxquad.config import scenario

    return scenario.build(scenario.load(), jax.numpy.float64)


@pytest.fixture
def no_log(tmp_path, monkeypatch):
    """The system's temporary directory, where an internal error writes its log, moved to an empty
    folder that must stay empty."""
    logs = tmp_path / "logs"
    logs.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(logs))
    yield
    assert list(logs.iterdir()) == []
