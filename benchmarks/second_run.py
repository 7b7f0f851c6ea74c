"""How fast a command starts on its second run: ``jaxquad simulate`` (or ``jaxquad worst-case``) twice,
each in a fresh process, sharing a fresh persistent compilation cache (``jaxquad.app.compile_cache``).

    python benchmarks/second_run.py [--command simulate|worst-case] [--runs 2] [--repeats 3] [--out FILE] [-- ARGS ...]

ARGS are given to the command (default ``DEFAULT_ARGS``: the paper scenario in float32; for simulate
``--set output.figures=false``, the figures are drawn after the simulation and do not move its start;
for worst-case a 5 s budget and 64 Monte Carlo samples). ``--out`` defaults to
``benchmarks/results/second_run.json`` (simulate) and ``second_run_worst_case.json``.

Each run is ``python -c DRIVER COMMAND ARGS --out DIR``, where DRIVER does what the ``jaxquad`` program
does (``compile_cache.configure()``, then ``cli.main``) after importing JAX and the modules that
the command imports before it simulates, and writes the wall-clock time once those imports
are done on stderr. Two moments of each run, on the wall clock of this machine:

* *imports done*: the time the driver writes after its imports;
* *simulating started*: the time this script reads the command's first progress line from the run's
  stderr, a pipe. ``jaxquad simulate`` writes "simulating   0.0 %" when the first chunk is about to
  run, after the scenario is read and built, the rollout traced and its programs compiled (or
  loaded from the cache). ``jaxquad worst-case`` writes its first line ("iteration=1") when the
  search's first iteration has run, after its programs are traced and compiled (or loaded: its
  traced programs too, ``app.exported``): a moment later than its start by one iteration.

``start_s`` is the second minus the first: what a second run should bring under 2 s. A module
imported after *imports done* counts in ``start_s``, and so does the pipe's delay. The JSON also
holds each run's compile time (``timing_s.compile`` of its ``summary.json``), its wall time and the
entries in the cache after it. The runs are repeated ``--repeats`` times, each time with a fresh
cache, and ``median`` holds each run's median over the repeats (the machine is shared: the load
averages are in the JSON).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from simulate import _environment, _loadavg

RESULTS = Path(__file__).resolve().parent / "results"
IMPORTED = "imports done at "
# command -> its default arguments, its first progress line, the modules it imports before it simulates
COMMANDS = {
    "simulate": (
        ["--set", "output.figures=false"],
        "simulating   0.0 %",
        "jaxquad.app.commands.simulate, jaxquad.app.io, jaxquad.app.study_dir, jaxquad.config.scenario, "
        "jaxquad.sim.metrics, jaxquad.sim.time_loop",
    ),
    "worst-case": (
        ["--budget", "5", "--set", "worst_case.samples=64"],
        "iteration=1",
        "jaxquad.app.commands.worst_case, jaxquad.app.worst_case_study, jaxquad.config.worst_case_plan, "
        "jaxquad.config.scenario, jaxquad.studies.worst_case",
    ),
}


def driver(command: str) -> str:
    """The driver's source (module docstring) for ``command``."""
    return f"""
import sys, time
from jaxquad.app import cli, compile_cache
compile_cache.configure()
import jax, jax.numpy
import {COMMANDS[command][2]}
print("{IMPORTED}" + repr(time.time()), file=sys.stderr, flush=True)
sys.exit(cli.main(sys.argv[1:]))
"""


def run_once(name: str, args: list[str], out: Path, cache: Path) -> dict:
    """One ``jaxquad NAME ARGS --out OUT`` in a fresh process, the cache in ``cache``: its moments."""
    env = {**os.environ, "JAXQUAD_COMPILATION_CACHE": str(cache), "PYTHONUNBUFFERED": "1"}
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    command = [sys.executable, "-c", driver(name), name, *args, "--out", str(out)]
    marker = COMMANDS[name][1]
    tic = time.time()
    proc = subprocess.Popen(command, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env)
    imported = started = None
    lines = []
    assert proc.stderr is not None
    for line in proc.stderr:
        now = time.time()
        lines.append(line.rstrip("\n"))
        if line.startswith(IMPORTED):
            imported = float(line[len(IMPORTED) :])
        elif started is None and marker in line:
            started = now
    code = proc.wait()
    wall = time.time() - tic
    if code != 0 or imported is None or started is None:
        raise SystemExit(f"jaxquad {name} failed (exit code {code}):\n" + "\n".join(lines[-20:]))
    summary = json.loads((out / "summary.json").read_text())
    # simulate's compile time; worst-case's first iteration, from the search's start (compiling included)
    compiled = (
        {"compile_s": summary["timing_s"]["compile"]}
        if name == "simulate"
        else {"first_iteration_s": summary["curve"][0][0]}
    )
    return {
        "imports_s": round(imported - tic, 3),
        "start_s": round(started - imported, 3),
        **{key: round(value, 3) for key, value in compiled.items()},
        "wall_s": round(wall, 3),
        "cache_entries": sum(1 for _ in cache.iterdir()),
    }


def _shown(run: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in run.items())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--runs", type=int, default=2, help="runs sharing one fresh cache (default 2)")
    parser.add_argument("--repeats", type=int, default=3, help="times the runs are repeated (default 3)")
    parser.add_argument("--command", choices=tuple(COMMANDS), default="simulate")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument("args", nargs="*", help="arguments of the command (after --)")
    options = parser.parse_args()
    args = options.args or COMMANDS[options.command][0]
    name = "second_run.json" if options.command == "simulate" else "second_run_worst_case.json"
    out_file = options.out or RESULTS / name
    started, load_before = datetime.datetime.now(datetime.UTC), _loadavg()
    repeats = []
    for repeat in range(options.repeats):
        with tempfile.TemporaryDirectory(prefix="jaxquad-second-run-") as folder:
            cache, runs = Path(folder) / "cache", []
            for i in range(options.runs):
                runs.append(run_once(options.command, args, Path(folder) / f"run{i}", cache))
                print(f"repeat {repeat + 1}, run {i + 1}: " + _shown(runs[-1]), file=sys.stderr)
            repeats.append(runs)
    median = [{k: statistics.median(r[i][k] for r in repeats) for k in repeats[0][i]} for i in range(options.runs)]
    for i, run in enumerate(median):
        print(f"median, run {i + 1}: " + _shown(run), file=sys.stderr)
    from jaxquad.app import io

    result = {
        "environment": _environment("second_run", "full", started, load_before),
        "command": options.command,
        "simulate_args" if options.command == "simulate" else "args": args,
        "moments": "start_s: from the driver's imports done to the first progress line read (module docstring)",
        "median": median,
        "repeats": repeats,
    }
    io.write_json(out_file, result)
    print(f"wrote {out_file}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
