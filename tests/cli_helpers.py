"""What the command tests share: a short scenario and float64 restored after each command."""

import jax
import pytest

SHORT = [
    "integration.duration=0.5",
    "metrics.window=0.5",
    "metrics.settle_time=0.25",
    "montecarlo.record_every=0.25",
    "output.figures=false",
]
SETS = [item for override in SHORT for item in ("--set", override)]


@pytest.fixture(autouse=True)
def _float64_after_each_command():
    """A command without --x64 turns x64 off for the process; the other tests run in float64."""
    yield
    jax.config.update("jax_enable_x64", True)
