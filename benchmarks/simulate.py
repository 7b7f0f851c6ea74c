"""Simulation speed of jaxquad: one long rollout and batched rollouts, in float32 and float64.

    python benchmarks/simulate.py [--quick] [--out benchmarks/results/simulate.json]

Measures, for each precision:

* the default "paper" scenario (100 s, RK4, dt = 1 ms; 10 s with ``--quick``), metrics only
  (``SimConfig.log_every = 0``): trace + lower time, XLA compile time, and the run time after
  compilation (best of N, each call ended by ``jax.block_until_ready``);
* batched rollouts through ``Simulator(controller, config, batch_axes=("plant", "x0")).run_batch``
  over a seeded batch of uncertainty samples (sample 0 is the paper's truth and initial state;
  the others have perturbed mass/inertia amplitudes and phases and perturbed initial positions),
  for batches of 1, 64 and 1024 (1 and 64 with ``--quick``) over a short horizon: first-call
  time (trace + compile + one run), best run time after compilation, and throughput
  ``batch * steps / seconds`` [sample-steps/s].

Each precision runs in three variants, side by side in the same run (``VARIANTS``): ``fast``, the
loop as shipped (XLA:CPU options of ``jaxquad.sim.xla_flags``, staged feed-forward); ``one_kernel``,
the same without multi-output fusion (the time loop as one kernel, each shared value recomputed in
each consuming fusion: the loop shipped before that option); and ``plain``,
the same loop under XLA's default settings with the feed-forward by nested jvps (the loop of
jaxquad 0.2.0); the table gives the ratios plain / fast and one_kernel / fast of each time.

``jax_enable_x64`` and ``XLA_FLAGS`` are process-wide, so each (precision, variant) runs in its own
subprocess (this script re-invoked with ``--worker --precision P --variant V``; it prints one JSON
object on stdout). The parent prints a table (rows: measurements, columns: precision/variant) and
writes the JSON atomically with ``jaxquad.app.io.write_json``. JAX's persistent compilation cache is
switched off in the workers so that compile times are true cold-compile times.

Target: the default 100 s run in under 0.5 s after compilation, compile under 10 s, on the 2-core
CPU; the JSON records the float32 fast run time divided by that 0.5 s target.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import platform
import shlex
import subprocess
import sys
import time
from pathlib import Path

PRECISIONS = ("float32", "float64")
# variant: (the options of jaxquad.sim.xla_flags.BACKEND_OPTIONS it runs with, None: all of them as
# shipped; controller.position.feedforward)
VARIANTS = {
    "fast": (None, "staged"),
    "one_kernel": (("xla_cpu_small_while_loop_byte_threshold",), "staged"),
    "plain": ((), "nested_jvp"),
}
TARGET_SECONDS = 0.5
TARGET = "default 100 s run in under 0.5 s after compilation (compile under 10 s) on the 2-core CPU"
RESULTS = Path(__file__).resolve().parent / "results"
SEED = 0

# name: (default-run duration [s], default-run repeats, batch sizes, batch horizons [s], batch repeats)
MODES = {
    "full": dict(
        default_duration=100.0,
        default_repeats=3,
        batches=(1, 64, 1024),
        horizons={1: 1.0, 64: 1.0, 1024: 1.0},
        batch_repeats=3,
    ),
    "quick": dict(
        default_duration=10.0, default_repeats=2, batches=(1, 64), horizons={1: 0.5, 64: 0.5}, batch_repeats=2
    ),
}


def _loadavg():
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def _source_fingerprint() -> str:
    """SHA-256 over the imported jaxquad package's .py files (detects edits between workers)."""
    import hashlib

    import jaxquad

    digest = hashlib.sha256()
    root = Path(jaxquad.__file__).resolve().parent
    for path in sorted(root.rglob("*.py")):
        digest.update(str(path.relative_to(root)).encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()[:16]


def _git_state() -> dict:
    root = Path(__file__).resolve().parent.parent

    def git(*args):
        try:
            proc = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
        except (OSError, subprocess.TimeoutExpired):
            return None
        return proc.stdout if proc.returncode == 0 else None

    commit = git("rev-parse", "HEAD")
    status = git("status", "--porcelain", "--", "jaxquad")
    return {
        "commit": None if commit is None else commit.strip(),
        "jaxquad_modified": None if status is None else [line[3:] for line in status.splitlines() if line],
    }


def _environment(benchmark: str, mode: str, started, load_before) -> dict:
    """Where and how a benchmark ran: command, date, versions, platform, CPUs, load, git state."""
    import jax

    try:
        affinity = len(os.sched_getaffinity(0))
    except AttributeError:
        affinity = None
    return {
        "benchmark": benchmark,
        "command": " ".join(shlex.quote(a) for a in [Path(sys.executable).name] + sys.argv),
        "mode": mode,
        "date": started.isoformat(timespec="seconds"),
        "jax_version": jax.__version__,
        "jaxlib_version": getattr(__import__("jaxlib"), "__version__", None),
        "python_version": platform.python_version(),
        "platform": platform.platform(),
        "machine": platform.machine(),
        "processor": platform.processor(),
        "cpu_count": os.cpu_count(),
        "cpu_affinity": affinity,
        "load_average_1_5_15min": {"start": load_before, "end": _loadavg()},
        "git": _git_state(),
    }


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


# ----------------------------------------------------------------------------------------------
# Worker: one precision, in its own process.
# ----------------------------------------------------------------------------------------------


def _perturbed_batch(setup, size: int, dtype, seed: int):
    """A batch of ``size`` plants and initial states; sample 0 is the scenario's own."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxquad.math.vector import Vector3

    rng = np.random.default_rng(seed)
    stack = lambda leaf: jnp.broadcast_to(leaf, (size,) + leaf.shape)
    plant = jax.tree.map(stack, setup.plant)
    x0 = jax.tree.map(stack, setup.x0)
    truth = plant.truth

    def perturb(profile):
        # Amplitude scaled by U(0.5, 1.5), phase shifted by U(-pi, pi); sample 0 unchanged.
        scale = rng.uniform(0.5, 1.5, size)
        shift = rng.uniform(-np.pi, np.pi, size)
        scale[0], shift[0] = 1.0, 0.0
        return profile._replace(
            amplitude=profile.amplitude * jnp.asarray(scale, dtype), phase=profile.phase + jnp.asarray(shift, dtype)
        )

    truth = truth._replace(mass=perturb(truth.mass), inertia=Vector3(*map(perturb, truth.inertia)))
    offset = rng.normal(0.0, 0.5, (size, 3))  # initial position perturbation [m]
    offset[0] = 0.0
    x0 = x0._replace(pos=x0.pos + Vector3.from_array(jnp.asarray(offset, dtype)))
    return plant._replace(truth=truth), x0


def _best_of(fn, repeats: int):
    import jax

    times, out = [], None
    for _ in range(repeats):
        tic = time.perf_counter()
        out = jax.block_until_ready(fn())
        times.append(time.perf_counter() - tic)
    return min(times), times, out


def worker(precision: str, mode: str, variant: str) -> dict:
    import jax

    jax.config.update("jax_enable_x64", precision == "float64")
    if "jax_enable_compilation_cache" in jax.config.values:
        jax.config.update("jax_enable_compilation_cache", False)
    import jax.numpy as jnp
    import numpy as np

    from jaxquad.config import scenario
    from jaxquad.sim.rollout import Simulator, rollout

    plan = MODES[mode]
    dtype = jnp.dtype(precision)
    out: dict = {
        "precision": precision,
        "variant": variant,
        "xla_flags": os.environ.get("XLA_FLAGS", ""),
        "devices": [str(d) for d in jax.devices()],
        "jaxquad_source_sha256": _source_fingerprint(),
        "load_average_1_5_15min": {"start": _loadavg()},
    }

    # --- Default scenario, metrics only -------------------------------------------------------
    duration = plan["default_duration"]
    feedforward = VARIANTS[variant][1]
    doc = scenario.load(
        overrides=[f"integration.duration={duration!r}", f"controller.position.feedforward={feedforward!r}"]
    )
    setup = scenario.build(doc, dtype)
    config = dataclasses.replace(setup.config, log_every=0)
    assert setup.x0.pos.x.dtype == dtype, (setup.x0.pos.x.dtype, dtype)
    args = (setup.gains, setup.plant, setup.reference, setup.x0)
    run = jax.jit(lambda g, p, r, x: rollout(setup.controller, config, g, p, r, x))

    _log(f"[{precision}] default run: {duration:g} s, {config.n_steps} steps; compiling ...")
    tic = time.perf_counter()
    lowered = run.lower(*args)
    trace_s = time.perf_counter() - tic
    tic = time.perf_counter()
    compiled = lowered.compile()
    compile_s = time.perf_counter() - tic
    _log(
        f"[{precision}]   traced in {trace_s:.2f} s, compiled in {compile_s:.2f} s; running "
        f"{plan['default_repeats']}x ..."
    )
    best, times, result = _best_of(lambda: compiled(*args), plan["default_repeats"])
    metrics = result.metrics
    _log(f"[{precision}]   best run {best:.3f} s (all: {', '.join(f'{t:.3f}' for t in times)})")
    out["default_run"] = {
        "duration_s": duration,
        "n_steps": config.n_steps,
        "dt_s": config.dt,
        "integrator": config.integrator,
        "mode": config.mode,
        "log_every": config.log_every,
        "trace_lower_s": trace_s,
        "compile_s": compile_s,
        "run_best_s": best,
        "run_all_s": times,
        "repeats": plan["default_repeats"],
        "steps_per_s": config.n_steps / best,
        "seconds_per_simulated_second": best / duration,
        "run_s_extrapolated_to_100s": best * 100.0 / duration,
        "diverged": bool(metrics.diverged),
        "pos_rms_m": float(metrics.pos_rms),
        "pos_rms_window_m": float(metrics.pos_rms_window),
        "att_rms_window_deg": float(metrics.att_rms_window_deg),
    }

    # --- Batched rollouts ---------------------------------------------------------------------
    out["batch"] = []
    for size in plan["batches"]:
        horizon = plan["horizons"][size]
        bconfig = dataclasses.replace(
            setup.config,
            duration=horizon,
            log_every=0,
            metrics_window=min(setup.config.metrics_window, horizon),
            settle_time=min(setup.config.settle_time, horizon),
        )
        sim = Simulator(setup.controller, bconfig, batch_axes=("plant", "x0"))
        plant, x0 = _perturbed_batch(setup, size, dtype, SEED)
        call = lambda: sim.run_batch(setup.gains, plant, setup.reference, x0)  # noqa: B023
        _log(f"[{precision}] batch {size}: {horizon:g} s horizon, {bconfig.n_steps} steps; first call ...")
        tic = time.perf_counter()
        jax.block_until_ready(call())
        first_s = time.perf_counter() - tic
        best, times, result = _best_of(call, plan["batch_repeats"])
        steps = bconfig.n_steps
        _log(
            f"[{precision}]   first call {first_s:.2f} s, best run {best:.3f} s, "
            f"{size * steps / best:,.0f} sample-steps/s"
        )
        out["batch"].append(
            {
                "batch": size,
                "horizon_s": horizon,
                "n_steps": steps,
                "first_call_s": first_s,
                "compile_s_estimate": max(0.0, first_s - best),
                "run_best_s": best,
                "run_all_s": times,
                "repeats": plan["batch_repeats"],
                "sample_steps_per_s": size * steps / best,
                "compilations": sim.compilations,
                "diverged": int(np.sum(np.asarray(result.metrics.diverged))),
            }
        )
    out["load_average_1_5_15min"]["end"] = _loadavg()
    return out


# ----------------------------------------------------------------------------------------------
# Parent: one subprocess per precision, then the table and the JSON.
# ----------------------------------------------------------------------------------------------


def _worker_environment(variant: str) -> dict:
    """The environment of a worker: this one's, with the backend options of ``xla_flags`` that the
    variant names and no others."""
    from jaxquad.sim import xla_flags

    env = dict(os.environ)
    keys = VARIANTS[variant][0]
    keys = xla_flags.BACKEND_OPTIONS if keys is None else keys
    options = {key: xla_flags.BACKEND_OPTIONS[key] for key in keys}
    env["XLA_FLAGS"] = xla_flags.replaced_options(env.get("XLA_FLAGS", ""), options)
    return env


def _run_worker(precision: str, mode: str, variant: str) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--precision", precision, "--variant", variant]
    if mode == "quick":
        cmd.append("--quick")
    tic = time.perf_counter()
    # stderr passes through (progress)
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, env=_worker_environment(variant))
    wall = time.perf_counter() - tic
    if proc.returncode != 0:
        failed = f"worker exited with status {proc.returncode}"
        return {"precision": precision, "variant": variant, "error": failed, "worker_wall_s": wall}
    lines = [line for line in proc.stdout.splitlines() if line.strip()]
    try:
        data = json.loads(lines[-1])
    except (IndexError, json.JSONDecodeError) as err:
        failed = f"worker printed no JSON ({err})"
        return {"precision": precision, "variant": variant, "error": failed, "worker_wall_s": wall}
    data["worker_wall_s"] = wall
    return data


def _table(results: dict, plan: dict) -> str:
    cols = list(results)
    rows: list[tuple[str, list[str]]] = []

    def get(precision, fn):
        data = results[precision]
        if "error" in data:
            return "error"
        try:
            return fn(data)
        except (KeyError, IndexError, StopIteration):
            return "-"

    duration = plan["default_duration"]
    d = lambda key, fmt: lambda data: fmt.format(data["default_run"][key])
    rows.append(
        (f"default run ({duration:g} s): trace+lower [s]", [get(p, d("trace_lower_s", "{:.2f}")) for p in cols])
    )
    rows.append((f"default run ({duration:g} s): compile [s]", [get(p, d("compile_s", "{:.2f}")) for p in cols]))
    rows.append(
        (
            f"default run ({duration:g} s): run, best of {plan['default_repeats']} [s]",
            [get(p, d("run_best_s", "{:.3f}")) for p in cols],
        )
    )
    if duration != 100.0:
        rows.append(
            (
                "default run: run extrapolated to 100 s [s]",
                [get(p, d("run_s_extrapolated_to_100s", "{:.2f}")) for p in cols],
            )
        )
    rows.append(("default run: steps/s", [get(p, d("steps_per_s", "{:,.0f}")) for p in cols]))
    rows.append(
        (
            f"default run: 100 s run / {TARGET_SECONDS:g} s target",
            [
                get(p, lambda data: f"{data['default_run']['run_s_extrapolated_to_100s'] / TARGET_SECONDS:.2f}x")
                for p in cols
            ],
        )
    )
    rows.append(("default run: pos RMS, final window [m]", [get(p, d("pos_rms_window_m", "{:.4g}")) for p in cols]))
    columns = (
        ("first call [s]", "first_call_s", "{:.2f}"),
        (f"run, best of {plan['batch_repeats']} [s]", "run_best_s", "{:.3f}"),
        ("sample-steps/s", "sample_steps_per_s", "{:,.0f}"),
        ("diverged samples", "diverged", "{}/{size}"),
    )
    for size in plan["batches"]:
        horizon = plan["horizons"][size]
        steps = next((b["n_steps"] for r in results.values() for b in r.get("batch", []) if b["batch"] == size), "?")
        label = f"batch {size} ({horizon:g} s, {steps} steps)"

        def cell(name, fmt, size=size):
            return lambda data: fmt.format(next(b for b in data["batch"] if b["batch"] == size)[name], size=size)

        rows += [(f"{label}: {title}", [get(p, cell(name, fmt)) for p in cols]) for title, name, fmt in columns]

    width = max(len(label) for label, _ in rows)
    colw = max([12] + [len(v) for _, vals in rows for v in vals])
    lines = [
        f"{'measurement'.ljust(width)}  " + "  ".join(c.rjust(colw) for c in cols),
        "-" * (width + (colw + 2) * len(cols)),
    ]
    lines += [f"{label.ljust(width)}  " + "  ".join(v.rjust(colw) for v in vals) for label, vals in rows]
    return "\n".join(lines)


def _speedups(results: dict, precisions) -> dict:
    """Per precision and slower variant (``plain``, ``one_kernel``), its compile and run times (default
    run, largest batch) over the fast variant's."""
    speedups = {}
    for precision in precisions:
        fast = results[f"{precision}/fast"]
        for variant in VARIANTS:
            other = results[f"{precision}/{variant}"]
            if variant == "fast" or "error" in fast or "error" in other:
                continue
            largest = f"batch {fast['batch'][-1]['batch']} run"
            speedups[f"{precision}: {variant} / fast"] = {
                "default run compile": other["default_run"]["compile_s"] / fast["default_run"]["compile_s"],
                "default run": other["default_run"]["run_best_s"] / fast["default_run"]["run_best_s"],
                largest: other["batch"][-1]["run_best_s"] / fast["batch"][-1]["run_best_s"],
            }
    return speedups


def parent(args) -> int:
    import jax

    from jaxquad.app import io

    mode = "quick" if args.quick else "full"
    plan = MODES[mode]
    precisions = [args.precision] if args.precision else list(PRECISIONS)
    out_path = args.out or RESULTS / ("simulate_quick.json" if args.quick else "simulate.json")
    started = datetime.datetime.now(datetime.UTC)
    load_before = _loadavg()
    tic = time.perf_counter()
    results = {}
    for precision in precisions:
        for variant in VARIANTS:
            _log(f"== {precision}, {variant} ({mode}) ==")
            results[f"{precision}/{variant}"] = _run_worker(precision, mode, variant)
    speedups = _speedups(results, precisions)

    f32 = results.get("float32/fast", {}).get("default_run")
    ratio = None if f32 is None else f32["run_s_extrapolated_to_100s"] / TARGET_SECONDS
    data = {
        **_environment("simulate", mode, started, load_before),
        "jaxquad_source_sha256": sorted({r.get("jaxquad_source_sha256") for r in results.values()} - {None}),
        "seed": SEED,
        "plan": {k: (list(v) if isinstance(v, tuple) else v) for k, v in plan.items()},
        "target": TARGET,
        "target_s": TARGET_SECONDS,
        "float32_default_run_s_per_100s": None if f32 is None else f32["run_s_extrapolated_to_100s"],
        "float32_default_run_over_target": ratio,
        "float32_default_run_measured_duration_s": None if f32 is None else f32["duration_s"],
        "over_fast": speedups,
        "results": results,
        "total_wall_s": time.perf_counter() - tic,
    }
    io.write_json(out_path, data)

    print()
    print(
        f"jaxquad simulate benchmark ({mode}), jax {jax.__version__}, {platform.platform()}, "
        f"{os.cpu_count()} CPUs, load average {load_before} at start, {data['load_average_1_5_15min']['end']} at end"
    )
    print(_table(results, plan))
    for name, ratios in speedups.items():
        print(f"{name} = " + ", ".join(f"{what} {value:.2f}x" for what, value in ratios.items()))
    if ratio is not None:
        extrapolated = "" if f32["duration_s"] == 100.0 else f" (extrapolated from {f32['duration_s']:g} s)"
        print(
            f"\ntarget: {TARGET}\nfloat32 100 s run{extrapolated}: {f32['run_s_extrapolated_to_100s']:.2f} s = "
            f"{ratio:.2f}x the target ({'met' if ratio <= 1.0 else 'not met'})"
        )
    if len(data["jaxquad_source_sha256"]) > 1:
        print("WARNING: the jaxquad sources changed between the workers; the columns ran different code")
    if data["git"]["jaxquad_modified"]:
        print(
            f"note: uncommitted changes in {', '.join(data['git']['jaxquad_modified'])} "
            f"(commit {str(data['git']['commit'])[:10]})"
        )
    print(f"wrote {out_path}")
    return 1 if any("error" in r for r in results.values()) else 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--quick", action="store_true", help="smoke run: 10 s default run, batches 1 and 64 over 0.5 s, fewer repeats"
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="JSON output (default: benchmarks/results/simulate.json, or simulate_quick.json with --quick)",
    )
    parser.add_argument(
        "--precision",
        choices=PRECISIONS,
        default=None,
        help="only this precision (default: both; each precision and variant in its own subprocess)",
    )
    parser.add_argument("--variant", choices=tuple(VARIANTS), default="fast", help=argparse.SUPPRESS)
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        if args.precision is None:
            parser.error("--worker needs --precision")
        result = worker(args.precision, "quick" if args.quick else "full", args.variant)
        sys.stdout.write(json.dumps(result) + "\n")
        return 0
    return parent(args)


if __name__ == "__main__":
    sys.exit(main())
