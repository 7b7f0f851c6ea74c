"""Output locations refused by a fresh ``jaxquad`` process before it imports JAX (importing JAX takes
seconds; the refusal takes a fraction of one): a file, a place that cannot be written, a directory
of another command's run and one of a run with other settings, for every command."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
from cli_helpers import SETS, SHORT

from jaxquad.app import run_dir
from jaxquad.config import identity, scenario

ROOT = Path(__file__).resolve().parents[1]
# jaxquad ARGV in a new process; prints whether JAX was imported by the time it returned.
SCRIPT = "import sys; from jaxquad.app import cli; code = cli.main(sys.argv[1:]); print('jax' in sys.modules, code)"


def _fresh(*args) -> tuple:
    """``(exit code, stderr lines, JAX imported, seconds)`` of ``jaxquad ARGS`` in a new Python process."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    tic = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT, *map(str, args)], capture_output=True, text=True, env=env, cwd=ROOT
    )
    seconds = time.perf_counter() - tic
    imported, code = proc.stdout.split()  # main() returned (the script itself exits with 0)
    return int(code), [line for line in proc.stderr.splitlines() if line.strip()], imported == "True", seconds


def _earlier(folder: Path, command: str, settings: dict) -> Path:
    """A directory holding a finished earlier run of ``command`` with ``settings``."""
    run_dir.prepare(folder, "--out", command, settings)
    run_dir.finished(folder)
    return folder


def _scenario_settings(*overrides) -> dict:
    return identity.settings(scenario.load(overrides=list(overrides)), dtype="float32")


ARGS = {  # the settings each command is run with
    "simulate": SETS,
    "montecarlo": SETS,
    "tune": [item for override in [*SHORT, "tune.bounds.mu1=[1.0, 50.0]"] for item in ("--set", override)],
    "compare": ["--samples", "3", "--scenarios", "paper"],
}


def _other_settings(command: str) -> dict:
    """The settings of an earlier run that differ from ``ARGS[command]``'s in one key, and its name."""
    if command == "compare":
        return {"compare.samples": 2, "compare.scenarios": ["paper"], "dtype": "float32"}  # as run.json holds them
    return _scenario_settings(
        "integration.duration=1", *SHORT[1:], *(["tune.bounds.mu1=[1.0, 50.0]"] * (command == "tune"))
    )


@pytest.mark.parametrize("command", ["simulate", "montecarlo", "tune", "compare"])
def test_a_fresh_process_refuses_an_output_location_before_importing_jax(tmp_path, command):
    (tmp_path / "file").write_text("mine")
    other_command = _earlier(tmp_path / "other_command", "tune" if command == "simulate" else "simulate", {})
    other_settings = _earlier(tmp_path / "other_settings", command, _other_settings(command))
    changed = "compare.samples: 2 -> 3" if command == "compare" else "integration.duration: 1 -> 0.5"
    cases = {
        tmp_path / "file": "is a file, not a directory; choose another --out",
        "/proc/jaxquad/run": "cannot write in '/proc' (No such file or directory); choose another --out",
        other_command: f"holds a `jaxquad {'tune' if command == 'simulate' else 'simulate'}` run, not a {command} "
        "one; choose another --out",
        other_settings: f"holds a {command} run of other settings ({changed}); pass --overwrite to replace it "
        "or choose another --out",
    }
    seconds = {}
    for out, problem in cases.items():
        code, lines, jax_imported, seconds[str(out)] = _fresh(command, *ARGS[command], "--out", out)
        assert (code, lines, jax_imported) == (2, [f"jaxquad {command}: error: --out = {str(out)!r}: {problem}"], False)
    print(f"{command}: seconds of each refusal, new process included: {json.dumps(seconds)}")  # not asserted
    assert (tmp_path / "file").read_text() == "mine"


def test_scenario_files_merge_before_validation_as_the_schema_does():
    """``config.files`` merges without the schema: the tables whose ``kind`` is a key are the schema's."""
    from jaxquad.config import files, schema

    assert set(files.KIND_IS_A_KEY) == {path for path, keys in schema.SECTIONS.items() if "kind" in keys}
    assert not set(files.KIND_IS_A_KEY) & set(schema.KINDED)
