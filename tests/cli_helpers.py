"""What the command tests share: a short scenario, float64 restored after each command and a short tuning run."""

import json
import subprocess
import sys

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


TUNING = [
    "--x64",
    "--no-evaluate",
    *SETS,
    *("--set", "tune.iterations=30", "--set", "tune.checkpoint_every=1", "--set", "tune.validate_every=10"),
    *("--set", "tune.train.samples=2", "--set", "tune.validation.samples=2", "--set", "tune.train.duration=0.5"),
    *("--set", "tune.bounds.mu1=[1.0, 50.0]", "--set", "tune.gradient=forward"),
]


def tune_process(folder, *extra) -> subprocess.Popen:
    """``jaxquad tune TUNING --out FOLDER EXTRA`` started in a new process (stderr piped)."""
    return subprocess.Popen(
        [sys.executable, "-m", "jaxquad.app.cli", "tune", *TUNING, "--out", str(folder), *extra],
        stderr=subprocess.PIPE,
        text=True,
    )


def tuned(folder) -> tuple:
    """What a tuning run leaves: its gains file and its history without the times."""
    history = json.loads((folder / "history.json").read_text())
    return (folder / "gains.toml").read_text(), [{k: v for k, v in r.items() if k != "seconds"} for r in history]
