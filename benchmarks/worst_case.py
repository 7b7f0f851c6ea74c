"""Worst-case search: the gradient through the smooth surrogate against CMA-ES (full and separable)
and Monte Carlo (uniform knots, the signal families), at equal wall clock, compilation included.

    python benchmarks/worst_case.py [--budget 60] [--seeds 3] [--parallel 2] [--cases K8,K32,K128,D1024]

Every run searches the default ("paper") scenario's worst case with ``jaxquad.studies.worst_case``
as ``jaxquad worst-case`` does (``config.worst_case_plan``: 30 s horizon, 10 ms step, float32, the
final-window position RMS [m]) for ``--budget`` seconds from its own start, compilation included,
in a process of its own pinned to one core (``--parallel`` at a time, ``taskset``), with no
persistent compilation cache, so each pays its own compilation. The cases:

    K8, K32, K128   mass and the force's 3 axes (4 channels, |m/m0 − 1| <= 0.2, |f_i| <= 0.2 m0 g),
                    K knots each: 32, 128, 512 dimensions
    D1024           mass, inertia (|J_ii/J0_ii − 1| <= 0.2), force and torque (|τ_i| <= 0.5 J0_ii
                    rad/s²): 10 channels x 128 knots, 1280 dimensions

Afterwards (not charged to the budget) each run's best is re-flown in float64 at the scenario's own
step (1 ms) from the worst-case scenario it writes (``worst_scenario``), which confirms its cost.
Writes ``benchmarks/results/worst_case.json``::

    {"budget_s", "environment", "cases": {CASE: {"dims", "methods": {METHOD: {"worst": [per seed],
     "median", "confirmed": [float64 / search cost per seed], "iterations": [...], "evaluations": [...],
     "compile_s": [first iteration's seconds], "curve": [[t, median best], ...], ("p999": uniform
     Monte Carlo's 99.9th percentile of all its samples)}}, "best_mc", "ratios"}}}

and ``benchmarks/results/worst_case.png`` (median best cost against time per case and method).
``--summary-only`` rebuilds both from the runs kept in ``benchmarks/results/worst_case_runs/``
(``environment.runs`` says when they were written and, in ``launch``, the command that ran them).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import shutil
import statistics
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from queue import Queue

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
from simulate import _environment, _loadavg, _log  # noqa: E402

METHODS = ("gradient", "cmaes", "sep_cmaes", "mc_uniform", "mc_families")
MASS_FORCE = {"worst_case.bounds.mass": 0.2, "worst_case.bounds.force": 0.2}
CASES = {
    "K8": {**MASS_FORCE, "worst_case.knots": 8},
    "K32": {**MASS_FORCE, "worst_case.knots": 32},
    "K128": {**MASS_FORCE, "worst_case.knots": 128},
    "D1024": {**MASS_FORCE, "worst_case.bounds.inertia": 0.2, "worst_case.bounds.torque": 0.5, "worst_case.knots": 128},
}
RUNS = Path(os.environ.get("WORST_CASE_RUNS", HERE / "results" / "worst_case_runs"))


def run_one(case: str, method: str, seed: int, budget: float, out: Path) -> None:
    """One search (module docstring) in this process; writes its JSON to ``out``."""
    from jaxquad.sim import xla_flags

    xla_flags.configure()
    import jax
    import jax.numpy as jnp

    import jaxquad as jq
    from jaxquad.app import io
    from jaxquad.config import worst_case_plan
    from jaxquad.sim.rollout import Simulator
    from jaxquad.studies import worst_case

    changes = {**CASES[case], "worst_case.method": method, "worst_case.seed": seed, "worst_case.budget": budget}
    scenario = jq.load().with_(changes)
    plan = worst_case_plan.plan(scenario, jnp.float32)
    found = worst_case.run(worst_case.make(plan.problem, plan.settings, jnp.float32), plan.budget)
    state = found.state
    jax.config.update("jax_enable_x64", True)
    setup = jq.build(worst_case_plan.worst_scenario(scenario, found), "float64")
    metrics = Simulator(setup.controller, setup.config).run(setup.gains, setup.plant, setup.reference, setup.x0).metrics
    confirmed = float(getattr(metrics, scenario.worst_case.objective))
    io.write_json(
        out,
        {
            "case": case,
            "method": method,
            "seed": seed,
            "dims": plan.problem.box.dims,
            "worst": state.cost,
            "diverged": state.diverged,
            "confirmed_cost": confirmed,
            "confirmed_diverged": bool(metrics.diverged),
            "iterations": state.iteration,
            "evaluations": state.evaluations,
            "seconds": state.seconds,
            "first_iteration_s": state.curve[0][0] if state.curve else None,
            "curve": state.curve,
            "p999": float(np.percentile(found.costs(), 99.9)) if method == "mc_uniform" else None,
        },
    )


def _launch(args, jobs: list) -> None:
    """Run ``jobs`` ((case, method, seed, path)) as ``--parallel`` worker processes, one core each."""
    cores: Queue = Queue()
    for core in range(args.parallel):
        cores.put(core % (os.cpu_count() or 1))
    env = {k: v for k, v in os.environ.items() if k != "JAX_COMPILATION_CACHE_DIR"}
    env["JAXQUAD_COMPILATION_CACHE"] = "off"
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=1").strip()
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(HERE.parent), env.get("PYTHONPATH")]))

    def one(job):
        case, method, seed, path = job
        core = cores.get()
        pin = ["taskset", "-c", str(core)] if shutil.which("taskset") and args.parallel > 1 else []
        command = [*pin, sys.executable, __file__, "--worker", case, method, str(seed), str(path)]
        tic = time.perf_counter()
        done = subprocess.run([*command, "--budget", str(args.budget)], env=env, capture_output=True, text=True)
        cores.put(core)
        status = "done" if done.returncode == 0 else f"failed: {done.stderr.strip().splitlines()[-3:]}"
        _log(f"  {path.stem}: {status} in {time.perf_counter() - tic:.0f} s")

    with ThreadPoolExecutor(args.parallel) as pool:
        list(pool.map(one, jobs))


def _median_curve(runs: list, budget: float) -> list:
    """The median over runs of the best cost so far, on a grid of 61 times over the budget, where every
    run has scored a candidate (None before)."""
    grid = np.linspace(0.0, budget, 61)
    rows = []
    for run in runs:
        times = np.array([t for t, _ in run["curve"]] or [budget])
        best = np.array([c for _, c in run["curve"]] or [np.nan])
        index = np.searchsorted(times, grid, side="right") - 1
        rows.append(np.where(index >= 0, best[np.clip(index, 0, None)], np.nan))
    median = np.median(np.array(rows), axis=0) if rows else grid * np.nan  # NaN until every run has one
    return [[float(t), None if np.isnan(c) else float(c)] for t, c in zip(grid, median)]


def summarise(runs: dict, budget: float) -> dict:
    """The cases' entries of worst_case.json from ``{case: {method: [run JSON per seed]}}``."""
    cases = {}
    for case, methods in runs.items():
        entry: dict = {"dims": next(iter(methods.values()))[0]["dims"], "methods": {}}
        for method, seeds in methods.items():
            worst = [run["worst"] for run in seeds]
            record = {
                "worst": worst,
                "median": statistics.median(worst),
                "spread": [min(worst), max(worst)],
                "diverged": [run["diverged"] for run in seeds],
                "confirmed": [run["confirmed_cost"] / run["worst"] for run in seeds],
                "iterations": [run["iterations"] for run in seeds],
                "evaluations": [run["evaluations"] for run in seeds],
                "compile_s": [run["first_iteration_s"] for run in seeds],
                "curve": _median_curve(seeds, budget),
            }
            if method == "mc_uniform":
                record["p999"] = statistics.median(run["p999"] for run in seeds)
            entry["methods"][method] = record
        found = entry["methods"]
        mc = [found[m]["median"] for m in ("mc_uniform", "mc_families") if m in found]
        entry["best_mc"] = max(mc) if mc else None
        if "gradient" in found:
            g = found["gradient"]["median"]
            entry["ratios"] = {
                "gradient_over_best_mc": g / entry["best_mc"] if mc else None,
                "gradient_over_uniform_p999": g / found["mc_uniform"]["p999"] if "mc_uniform" in found else None,
                **{f"gradient_over_{m}": g / found[m]["median"] for m in ("cmaes", "sep_cmaes") if m in found},
            }
        cases[case] = entry
    return cases


def figure(cases: dict, budget: float, path: Path) -> None:
    """Median best cost against wall clock, one panel per case."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = min(2, len(cases))
    rows = -(-len(cases) // columns)
    fig, axes = plt.subplots(rows, columns, figsize=(6.0 * columns, 3.8 * rows), squeeze=False, sharey=True)
    for ax, (case, entry) in zip(axes.flat, cases.items()):
        for method, record in entry["methods"].items():
            points = [(t, c) for t, c in record["curve"] if c is not None]
            if points:
                ax.plot(*zip(*points), label=method)
        ax.set_title(f"{case}: {entry['dims']} dimensions")
        ax.set_xlabel("wall clock [s], compilation included")
        ax.set_xlim(0.0, budget)
        ax.grid(alpha=0.3)
    for row in axes:
        row[0].set_ylabel("worst pos_rms_window found [m]")
    axes.flat[0].legend(loc="lower right", fontsize=8)
    fig.suptitle("Worst-case search, paper scenario (median of the seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def _table(cases: dict) -> str:
    lines = [f"{'case':6} {'dims':>5} " + " ".join(f"{m:>12}" for m in METHODS) + f" {'uniform p99.9':>14}"]
    for case, entry in cases.items():
        cells = [f"{entry['methods'][m]['median']:12.3f}" if m in entry["methods"] else f"{'-':>12}" for m in METHODS]
        p999 = entry["methods"].get("mc_uniform", {}).get("p999")
        lines.append(
            f"{case:6} {entry['dims']:5d} " + " ".join(cells) + f" {p999 if p999 is None else round(p999, 3)!s:>14}"
        )
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=float, default=60.0)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--parallel", type=int, default=2)
    parser.add_argument("--cases", default=",".join(CASES))
    parser.add_argument("--methods", default=",".join(METHODS))
    parser.add_argument("--out", type=Path, default=HERE / "results" / "worst_case.json")
    parser.add_argument("--summary-only", action="store_true")
    parser.add_argument("--worker", nargs=4, metavar=("CASE", "METHOD", "SEED", "OUT"))
    args = parser.parse_args()
    if args.worker:
        case, method, seed, out = args.worker
        run_one(case, method, int(seed), args.budget, Path(out))
        return
    from jaxquad.app import io

    started, load = datetime.datetime.now(), _loadavg()
    cases, methods = args.cases.split(","), args.methods.split(",")
    jobs = [
        (case, method, seed, RUNS / f"{case}-{method}-{seed}.json")
        for case in cases
        for seed in range(args.seeds)
        for method in methods
    ]
    mode = f"budget {args.budget:g} s, {args.seeds} seeds, {args.parallel} in parallel, one core each"
    if not args.summary_only:
        RUNS.mkdir(parents=True, exist_ok=True)
        io.write_json(RUNS / "launch.json", _environment("worst_case", mode, started, load))
        _log(f"{len(jobs)} runs of {args.budget:g} s, {args.parallel} at a time")
        _launch(args, jobs)
    runs: dict = {}
    for case, method, _, path in jobs:
        if path.exists():
            runs.setdefault(case, {}).setdefault(method, []).append(json.loads(path.read_text()))
    summary = summarise(runs, args.budget)
    environment = _environment("worst_case", mode, started, load)
    written = sorted(path.stat().st_mtime for _, _, _, path in jobs if path.exists())
    stamp = lambda t: datetime.datetime.fromtimestamp(t).isoformat(timespec="seconds")
    launch = RUNS / "launch.json"
    environment["runs"] = {  # when the runs summarised were written, and how they were launched
        "count": len(written),
        "first_written": stamp(written[0]) if written else None,
        "last_written": stamp(written[-1]) if written else None,
        "launch": json.loads(launch.read_text()) if launch.exists() else None,
    }
    io.write_json(args.out, {"budget_s": args.budget, "environment": environment, "cases": summary})
    figure(summary, args.budget, args.out.with_suffix(".png"))
    print(_table(summary))
    print(f"wrote {args.out} and {args.out.with_suffix('.png')}")


if __name__ == "__main__":
    main()
