"""Monte Carlo throughput of jaxquad against the same closed loop in plain NumPy.

    python benchmarks/montecarlo.py [--quick | --gpu] [--out benchmarks/results/montecarlo.json]

Measures sample-steps per second (samples x RK4 steps / seconds) of ``jaxquad.studies.montecarlo`` on the
default "paper" scenario (full QABC + QASMC loop, controller at every RK4 stage, dt = 1 ms) with
dispersed mass, inertia and initial state, for each batch size (one chunk of that many samples),
each precision (float32, float64) and each number of devices:

* CPU (default, ``--quick``): 1 and 2 host devices (``XLA_FLAGS=--xla_force_host_platform_device_count``);
* ``--gpu``: every local accelerator, batches up to 10^6 samples.

Each (precision, devices) pair runs in its own subprocess (this script with ``--worker``), since
both are process-wide, with jaxquad's XLA flags (``jaxquad.sim.xla_flags``). A measurement is the
second of two identical calls (the first compiles); it includes drawing the samples, the sharded
rollout and gathering the metrics. The horizon is chosen per batch so a call does a comparable
amount of work.

In the same run, ``benchmarks/numpy_loop.py`` (the same loop as a NumPy user would write it, with
finite-difference ω_d) is timed as a one-sample loop and vectorised over batches, float64. The
parent prints a table and writes the JSON atomically, with the ratios of the best float32 jaxquad
rate at batch >= 4096 on the most devices to both NumPy rates.
"""

from __future__ import annotations

import argparse
import datetime
import functools
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from simulate import _best_of, _environment, _loadavg, _log, _source_fingerprint

RESULTS = Path(__file__).resolve().parent / "results"
PRECISIONS = ("float32", "float64")
DISPERSION = [
    "montecarlo.truth.mass.amplitude={ kind = 'uniform', low = 0.1, high = 0.3 }",
    "montecarlo.truth.inertia.phase={ kind = 'uniform', low = -3.14, high = 3.14 }",
    "montecarlo.initial.position={ kind = 'normal', mean = 0.0, std = 0.5 }",
    "montecarlo.initial.attitude_deg={ kind = 'uniform', low = 0.0, high = 20.0 }",
]
# mode: (batch sizes, device counts (None: all local devices), target sample-steps per call, steps range)
MODES = {
    "full": dict(batches=(1, 16, 256, 1024, 4096, 16384), devices=(1, 2), work=1.5e5, steps=(10, 200)),
    "quick": dict(batches=(1, 64, 1024), devices=(1, 2), work=2e4, steps=(5, 50)),
    "gpu": dict(batches=(1, 256, 4096, 65536, 262144, 1048576), devices=(None,), work=2e7, steps=(10, 500)),
}
TARGETS = {"sample_steps_per_s": 5e6, "over_numpy_loop": 1000.0, "over_numpy_vectorised": 10.0}


def _steps(batch: int, plan: dict) -> int:
    low, high = plan["steps"]
    return int(min(high, max(low, plan["work"] // batch)))


def measure_study(precision: str, batch: int, steps: int, overrides=(), repeats: int = 1) -> dict:
    """Time one Monte Carlo study of the default scenario with ``DISPERSION`` and ``overrides``: ``batch``
    samples rounded up to the device count, in one chunk, over ``steps`` steps; the best of ``repeats``
    identical calls after a first that compiles."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxquad.config import dispersion, scenario
    from jaxquad.studies import montecarlo

    step = scenario.build(scenario.load(overrides=list(overrides)), jnp.dtype(precision)).config.step
    horizon = round(steps * step, 6)
    doc = scenario.load(
        overrides=[
            *overrides,
            f"integration.duration={horizon!r}",
            f"metrics.window={horizon!r}",
            "metrics.settle_time=0",
            f"montecarlo.record_every={horizon!r}",
            *DISPERSION,
        ]
    )
    size = -(-batch // jax.device_count()) * jax.device_count()
    setup = scenario.build(doc, jnp.dtype(precision))
    dispersions = dispersion.dispersions(doc, setup.gains)
    call = functools.partial(montecarlo.montecarlo, setup, dispersions, size, 0, chunk_size=size, record_every=horizon)
    tic = time.perf_counter()
    call()
    first = time.perf_counter() - tic
    seconds, runs, study = _best_of(call, repeats)
    rate = size * steps / seconds
    _log(
        f"[{precision}, {jax.device_count()} device(s)] batch {size:>7}: {steps} steps, first call {first:.1f} s, "
        f"run {seconds:.3f} s (best of {repeats}), {rate:,.0f} sample-steps/s"
    )
    return {
        "batch": size,
        "steps": steps,
        "first_call_s": first,
        "run_s": seconds,
        "runs_s": runs,
        "sample_steps_per_s": rate,
        "diverged": study.summary["diverged"]["count"],
        "pos_rms_m": float(np.sqrt(np.nanmean(study.columns["pos_rms"] ** 2))),
    }


def worker(precision: str, mode: str) -> dict:
    """Every batch size of ``mode`` in this process, at one precision."""
    import jax

    jax.config.update("jax_enable_x64", precision == "float64")

    plan = MODES[mode]
    return {
        "precision": precision,
        "devices": jax.device_count(),
        "device_kind": jax.devices()[0].device_kind,
        "backend": jax.default_backend(),
        "jaxquad_source_sha256": _source_fingerprint(),
        "batches": [measure_study(precision, batch, _steps(batch, plan)) for batch in plan["batches"]],
    }


def numpy_rate(batch: tuple, steps: int) -> float:
    """Sample-steps/s of benchmarks/numpy_loop.py over ``steps`` steps for a batch shape (``()``: one
    sample), float64, with normal(0, 0.5 m) initial position offsets."""
    import numpy as np
    import numpy_loop

    offsets = np.random.default_rng(0).normal(0.0, 0.5, tuple(batch) + (3,))
    state = numpy_loop.initial_state(batch, offsets)
    tic = time.perf_counter()
    numpy_loop.simulate(state, 1e-3, steps)
    return int(np.prod(batch)) * steps / (time.perf_counter() - tic)


def _numpy_rates(mode: str) -> dict:
    """Sample-steps/s of benchmarks/numpy_loop.py: one sample, then vectorised over batches (float64)."""
    plan = MODES[mode]
    steps = plan["steps"][0]
    one = numpy_rate((), 4 * steps)
    _log(f"[numpy] one sample: {one:,.0f} sample-steps/s")
    vectorised = []
    sizes = (1024, 4096) if mode == "gpu" else [b for b in plan["batches"] if 64 <= b <= 4096]
    for batch in sizes:
        value = numpy_rate((batch,), steps)
        _log(f"[numpy] vectorised, batch {batch}: {value:,.0f} sample-steps/s")
        vectorised.append({"batch": batch, "steps": steps, "sample_steps_per_s": value})
    return {"precision": "float64", "one_sample_sample_steps_per_s": one, "vectorised": vectorised}


def worker_env(devices: int | None) -> dict:
    """The environment of a worker process: this one's, with ``devices`` host devices (None: the
    platform's own) and jaxquad's XLA flags (``jaxquad.sim.xla_flags``)."""
    from jaxquad.sim import xla_flags

    env = dict(os.environ)
    if devices is not None:
        env["XLA_FLAGS"] = f"{env.get('XLA_FLAGS', '')} --xla_force_host_platform_device_count={devices}".strip()
    xla_flags.configure(env)
    return env


def run_json(cmd: list, devices: int | None, label: dict, cwd: Path | None = None) -> dict:
    """Run ``cmd`` (in ``cwd``) with ``worker_env(devices)``; the JSON object on the last line of its
    stdout, or ``label`` with an ``error`` if it failed. Its stderr (progress) passes through."""
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, env=worker_env(devices), cwd=cwd)
    lines = [line for line in proc.stdout.splitlines() if line.strip()]
    if proc.returncode != 0 or not lines:
        return {**label, "error": f"worker exited with status {proc.returncode}"}
    return json.loads(lines[-1])


def _run_worker(precision: str, devices, mode: str) -> dict:
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--precision", precision, "--mode", mode]
    return run_json(cmd, devices, {"precision": precision, "devices": devices})


def _table(runs: list, numpy: dict) -> str:
    columns = [f"{r['precision']}, {r['devices']} dev" for r in runs if "error" not in r]
    batches = sorted({b["batch"] for r in runs for b in r.get("batches", [])})
    lines = [f"{'batch':>8}  " + "  ".join(c.rjust(18) for c in columns)]
    for batch in batches:
        cells = []
        for r in (r for r in runs if "error" not in r):
            entry = next((b for b in r["batches"] if b["batch"] == batch), None)
            cells.append("-" if entry is None else f"{entry['sample_steps_per_s']:,.0f}")
        lines.append(f"{batch:>8}  " + "  ".join(c.rjust(18) for c in cells))
    lines.append(f"numpy one-sample loop (float64): {numpy['one_sample_sample_steps_per_s']:,.0f} sample-steps/s")
    for entry in numpy["vectorised"]:
        lines.append(
            f"numpy vectorised, batch {entry['batch']} (float64): {entry['sample_steps_per_s']:,.0f} sample-steps/s"
        )
    return "\n".join(lines)


def parent(args) -> int:
    import jax

    from jaxquad.app import io

    mode = "gpu" if args.gpu else "quick" if args.quick else "full"
    plan = MODES[mode]
    out_path = (
        args.out
        or RESULTS / {"full": "montecarlo.json", "quick": "montecarlo_quick.json", "gpu": "montecarlo_gpu.json"}[mode]
    )
    started = datetime.datetime.now(datetime.UTC)
    load_before = _loadavg()
    tic = time.perf_counter()
    runs = []
    for devices in plan["devices"]:
        for precision in PRECISIONS:
            _log(f"== {precision}, {devices or 'all'} device(s) ({mode}) ==")
            runs.append(_run_worker(precision, devices, mode))
    numpy = _numpy_rates(mode)

    most = max((r["devices"] for r in runs if "error" not in r), default=None)
    candidates = [
        b["sample_steps_per_s"]
        for r in runs
        if "error" not in r and r["precision"] == "float32" and r["devices"] == most
        for b in r["batches"]
        if b["batch"] >= 4096
    ]
    best = max(candidates, default=None)
    best_numpy = max((v["sample_steps_per_s"] for v in numpy["vectorised"]), default=None)
    ratios = (
        None
        if best is None
        else {
            "float32_best_sample_steps_per_s_batch_ge_4096": best,
            "devices": most,
            "over_numpy_loop": best / numpy["one_sample_sample_steps_per_s"],
            "over_numpy_vectorised": None if best_numpy is None else best / best_numpy,
        }
    )
    data = {
        **_environment("montecarlo", mode, started, load_before),
        "scenario": "paper, dt = 1 ms, RK4, controller at every stage; dispersion: " + "; ".join(DISPERSION),
        "plan": {k: list(v) if isinstance(v, tuple) else v for k, v in plan.items()},
        "jax": runs,
        "numpy": numpy,
        "ratios": ratios,
        "targets": TARGETS,
        "total_wall_s": time.perf_counter() - tic,
    }
    io.write_json(out_path, data)
    print(
        f"\njaxquad Monte Carlo benchmark ({mode}), jax {jax.__version__}, {platform.platform()}, "
        f"{os.cpu_count()} CPUs ({data['cpu_affinity']} usable), sample-steps/s:"
    )
    print(_table(runs, numpy))
    if ratios is not None:
        print(
            f"\nbest float32 rate at batch >= 4096 on {most} device(s): {best:,.0f} sample-steps/s "
            f"(target {TARGETS['sample_steps_per_s']:,.0f}); {ratios['over_numpy_loop']:,.0f}x the NumPy "
            f"one-sample loop (target {TARGETS['over_numpy_loop']:g}x)"
            + (
                ""
                if ratios["over_numpy_vectorised"] is None
                else f", {ratios['over_numpy_vectorised']:.2f}x vectorised NumPy (target "
                f"{TARGETS['over_numpy_vectorised']:g}x)"
            )
        )
    print(f"wrote {out_path}")
    return 1 if any("error" in r for r in runs) else 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--quick", action="store_true", help="smoke run: batches 1, 64, 1024 over a few steps")
    group.add_argument("--gpu", action="store_true", help="every local accelerator, batches up to 10^6")
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="JSON output (default: benchmarks/results/montecarlo.json, montecarlo_quick.json or montecarlo_gpu.json)",
    )
    parser.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--precision", choices=PRECISIONS, default=None, help=argparse.SUPPRESS)
    parser.add_argument("--mode", choices=tuple(MODES), default=None, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        sys.stdout.write(json.dumps(worker(args.precision, args.mode)) + "\n")
        return 0
    return parent(args)


if __name__ == "__main__":
    sys.exit(main())
