"""The command line's persistent compilation cache (``jaxquad.app.compile_cache``) and the rollout run
chunk by chunk from Python (``sim.time_loop.chunked``), which that cache can keep."""

import json
import os
import subprocess
import sys
from pathlib import Path

import jax
import numpy as np
import pytest
from cli_helpers import SETS, SHORT

from jaxquad.app import compile_cache
from jaxquad.config import scenario
from jaxquad.sim import time_loop

HIT = "Persistent compilation cache hit for 'jit__advance_program'"
MISS = "PERSISTENT COMPILATION CACHE MISS"


def test_the_directory_the_environment_names(tmp_path):
    home = Path.home() / ".cache" / "jaxquad" / "jax"
    assert compile_cache.directory({}) == home
    assert compile_cache.directory({"XDG_CACHE_HOME": str(tmp_path)}) == tmp_path / "jaxquad" / "jax"
    assert compile_cache.directory({"JAX_COMPILATION_CACHE_DIR": str(tmp_path)}) == tmp_path  # JAX's own wins
    given = {"JAXQUAD_COMPILATION_CACHE": str(tmp_path / "c"), "JAX_COMPILATION_CACHE_DIR": str(tmp_path)}
    assert compile_cache.directory(given) == tmp_path / "c"
    assert compile_cache.directory({"JAXQUAD_COMPILATION_CACHE": "off", "JAX_COMPILATION_CACHE_DIR": "x"}) is None


def test_configure_sets_what_jax_reads_on_import_and_only_before(tmp_path, monkeypatch):
    environ = {"XDG_CACHE_HOME": str(tmp_path)}
    assert compile_cache.configure(environ) is None  # this process imported JAX: nothing changes
    assert environ == {"XDG_CACHE_HOME": str(tmp_path)}
    monkeypatch.delitem(sys.modules, "jax")  # as before JAX's import (configure imports nothing)
    folder = tmp_path / "jaxquad" / "jax"
    assert compile_cache.configure(environ) == folder and folder.is_dir()
    assert environ["JAX_COMPILATION_CACHE_DIR"] == str(folder)
    assert environ["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] == "0.0"
    kept = {"JAXQUAD_COMPILATION_CACHE": str(tmp_path / "c"), "JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS": "2"}
    compile_cache.configure(kept)
    assert kept["JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS"] == "2"
    off = {"JAXQUAD_COMPILATION_CACHE": "off", "JAX_COMPILATION_CACHE_DIR": str(tmp_path)}
    assert compile_cache.configure(off) is None and off["JAX_ENABLE_COMPILATION_CACHE"] == "false"
    (tmp_path / "file").write_text("")
    unmade = {"JAXQUAD_COMPILATION_CACHE": str(tmp_path / "file" / "cache")}  # under a file: cannot be made
    assert compile_cache.configure(unmade) is None and unmade["JAX_ENABLE_COMPILATION_CACHE"] == "false"


@pytest.mark.parametrize(
    "overrides, chunks",
    [(SHORT, 100), ([*SHORT, "output.log_every=10"], 50), ([*SHORT, "output.trajectory=false"], 100)],  # 500 steps
)
def test_chunked_gives_the_rollout_and_its_progress(overrides, chunks):
    setup = scenario.build(scenario.load(overrides=overrides), jax.numpy.float64)
    arguments = (setup.gains, setup.plant, setup.reference, setup.x0)
    expected = []
    run = jax.jit(lambda *a: time_loop.rollout(setup.controller, setup.config, *a, progress=expected.append))
    one = jax.block_until_ready(run(*arguments))
    steps = []
    chunked = time_loop.chunked(setup.controller, setup.config, *arguments).compile()(*arguments, progress=steps.append)
    assert steps == [int(k) for k in expected] and len(steps) == chunks
    assert jax.tree.structure(chunked) == jax.tree.structure(one)
    # Other programs, compiled apart: equal to round-off (measured: bit for bit, except 1 ulp with blocks
    # of 10 steps per record)
    for a, b in zip(jax.tree.leaves(chunked), jax.tree.leaves(one), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-13, atol=1e-15)


def _simulate(folder: Path, cache: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "JAXQUAD_COMPILATION_CACHE": str(cache), "JAX_LOG_COMPILES": "1"}
    env["JAX_EXPLAIN_CACHE_MISSES"] = "1"  # a miss is logged at WARNING
    command = [sys.executable, "-m", "jaxquad.app.cli", "simulate", "--x64", *SETS, "--out", str(folder)]
    return subprocess.run(command, capture_output=True, text=True, env=env, timeout=600)


def test_a_second_simulate_compiles_nothing_and_gives_the_same_bits(tmp_path):
    cache = tmp_path / "cache"
    first = _simulate(tmp_path / "first", cache)
    assert first.returncode == 0, first.stderr
    entries = sorted(p.name for p in cache.iterdir())
    for program in ("start", "advance", "finish"):  # the rollout's programs are kept: none has a host callback
        assert any(name.startswith(f"jit__{program}_program-") for name in entries), entries
    assert MISS in first.stderr and "host callbacks" not in first.stderr
    second = _simulate(tmp_path / "second", cache)
    assert second.returncode == 0, second.stderr
    assert HIT in second.stderr and MISS not in second.stderr, second.stderr
    assert sorted(p.name for p in cache.iterdir()) == entries  # nothing new compiled, nothing written
    one, two = (json.loads((tmp_path / run / "summary.json").read_text()) for run in ("first", "second"))
    assert one["metrics"] == two["metrics"]
    with np.load(tmp_path / "first" / "trajectory.npz") as a, np.load(tmp_path / "second" / "trajectory.npz") as b:
        assert a.files == b.files
        for name in a.files:
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)
