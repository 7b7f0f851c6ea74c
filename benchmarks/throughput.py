"""Throughput of jaxquad next to a speed-of-light loop, a peer simulator and NumPy, in one run.

    python benchmarks/throughput.py [--quick] [--out benchmarks/results/throughput.json]

The same work for every entry: closed-loop quadrotor flights on a figure-8 (jaxquad's default
reference), RK4 at dt = 1 ms, float32, one batch of samples with dispersed initial positions, sharded
over 2 host devices (``--xla_force_host_platform_device_count=2``, with jaxquad's XLA flags,
``jaxquad.sim.xla_flags``); each entry runs in its own subprocess:

* jaxquad, continuous: ``jaxquad.studies.montecarlo`` on the default "paper" scenario (QABC + QASMC,
  controller at every RK4 stage, dispersion of ``montecarlo.py``);
* jaxquad, sampled: the same with ``integration.mode = 'sampled'`` and ``control_dt = dt`` (controller
  once per step, held);
* ceiling, every stage / held: ``ceiling.py``, a PD loop written only for speed, with the controller
  at every RK4 stage and once per step;
* crazyflow: ``crazyflow_peer.py``, crazyflow's own cascade and first-principles dynamics, in its own
  virtual environment (``crazyflow_env.VENV``, made from the package registry on first use, since
  crazyflow pins another jax);
* numpy: ``numpy_loop.py`` (jaxquad's laws in plain NumPy) vectorised over the batch, float64, one
  process, fewer steps.

A measurement is the best of ``REPEATS`` identical calls after a first that compiles, so that a
moment's load on this shared machine does not set an entry's rate. The rate is sample-steps per
second (samples × RK4 steps / seconds). The parent prints a table with each entry's rate and what
differs from the common work, the ratios of jaxquad to the others, and writes the JSON atomically.
"""

from __future__ import annotations

import argparse
import datetime
import importlib.metadata
import json
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import crazyflow_env
from montecarlo import measure_study, numpy_rate, run_json
from simulate import _best_of, _environment, _loadavg, _log

HERE = Path(__file__).resolve().parent
RESULTS = HERE / "results"
DEVICES = 2
DT = 1e-3
REPEATS = 3  # timed calls per measurement, after the one that compiles; the best counts
MODES = {
    "full": dict(batches=(4096, 16384), steps=1000, numpy_steps=20),
    "quick": dict(batches=(4096,), steps=200, numpy_steps=3),
}
SAMPLED = ["integration.mode='sampled'", f"integration.control_dt={DT!r}"]
# entry: (how it is run, what differs from the common work)
JAXQUAD = "divergence checks, all metrics, drawing the samples; paper start (5.6 m, 93 deg error)"
ENTRIES = {
    "jaxquad continuous": ("worker", f"QABC + QASMC at every RK4 stage; {JAXQUAD}"),
    "jaxquad sampled": ("worker", f"QABC + QASMC once per step (held); {JAXQUAD}"),
    "ceiling every stage": ("worker", "PD loop at every RK4 stage, no checks"),
    "ceiling held": ("worker", "PD loop once per step (held), no checks"),
    "crazyflow": ("crazyflow", "Mellinger cascade once per step, rotor dynamics; mass not dispersed"),
    "numpy": ("numpy", "jaxquad's laws, finite-difference w_d; float64, 1 process, {numpy_steps} steps"),
}
# ratio name: (numerator, denominator)
RATIOS = {
    "jaxquad continuous / ceiling every stage": ("jaxquad continuous", "ceiling every stage"),
    "jaxquad sampled / ceiling held": ("jaxquad sampled", "ceiling held"),
    "jaxquad continuous / crazyflow": ("jaxquad continuous", "crazyflow"),
    "jaxquad sampled / crazyflow": ("jaxquad sampled", "crazyflow"),
    "jaxquad continuous / numpy": ("jaxquad continuous", "numpy"),
}


def measure_ceiling(batch: int, steps: int, control_every_stage: bool) -> dict:
    """Time ``ceiling.simulate`` on a sharded float32 batch: the best of ``REPEATS`` identical calls after
    a first that compiles."""
    import ceiling
    import jax
    import numpy as np

    s0, mass = ceiling.sharded_batch(batch, np.float32)
    call = lambda: jax.block_until_ready(ceiling.simulate(s0, mass, DT, steps, control_every_stage, jax.device_count()))
    tic = time.perf_counter()
    call()
    first = time.perf_counter() - tic
    seconds, runs, (_, squared) = _best_of(call, REPEATS)
    _log(
        f"[ceiling, {jax.device_count()} device(s)] batch {batch}: {steps} steps, first call {first:.1f} s, "
        f"run {seconds:.3f} s (best of {REPEATS}), {batch * steps / seconds:,.0f} sample-steps/s"
    )
    return {
        "batch": batch,
        "steps": steps,
        "first_call_s": first,
        "run_s": seconds,
        "runs_s": runs,
        "sample_steps_per_s": batch * steps / seconds,
        "pos_rms_m": float(np.sqrt(np.mean(np.asarray(squared)) / steps)),
    }


def worker(entry: str, batch: int, steps: int) -> dict:
    """One jaxquad or ceiling entry in this process (float32, the devices of XLA_FLAGS)."""
    import jax

    measured = {
        "jaxquad continuous": lambda: measure_study("float32", batch, steps, repeats=REPEATS),
        "jaxquad sampled": lambda: measure_study("float32", batch, steps, SAMPLED, REPEATS),
        "ceiling every stage": lambda: measure_ceiling(batch, steps, True),
        "ceiling held": lambda: measure_ceiling(batch, steps, False),
    }[entry]()
    return {**measured, "devices": jax.device_count(), "jax_version": jax.__version__, "dtype": "float32"}


def run_entry(entry: str, batch: int, steps: int) -> dict:
    """One entry of the table at one batch size, in its own subprocess (numpy: in this process)."""
    how = ENTRIES[entry][0]
    label = {"entry": entry, "batch": batch}
    _log(f"== {entry}, batch {batch} ==")
    if how == "numpy":
        rate = numpy_rate((batch,), steps)
        return {**label, "steps": steps, "devices": 1, "dtype": "float64", "sample_steps_per_s": rate}
    sizes = ["--batch", str(batch), "--steps", str(steps)]
    if how == "crazyflow":
        try:
            python = crazyflow_env.python(_log)
        except (OSError, subprocess.CalledProcessError) as err:
            return {**label, "error": f"could not make crazyflow's environment: {err}"}
        # in its environment's folder, where MuJoCo writes its log
        cmd = [str(python), str(HERE / "crazyflow_peer.py"), *sizes, "--dt", repr(DT), "--repeats", str(REPEATS)]
        return {**label, **run_json(cmd, DEVICES, label, cwd=crazyflow_env.VENV)}
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", entry, *sizes]
    return {**label, **run_json(cmd, DEVICES, label)}


def ratios(results: list) -> dict:
    """``{batch: {ratio name: value}}`` for every ratio of ``RATIOS`` whose two entries ran."""
    rate = {(r["entry"], r["batch"]): r.get("sample_steps_per_s") for r in results}
    out = {}
    for batch in sorted({r["batch"] for r in results}):
        pairs = {name: (rate.get((a, batch)), rate.get((b, batch))) for name, (a, b) in RATIOS.items()}
        out[batch] = {name: a / b for name, (a, b) in pairs.items() if a and b}
    return out


def table(results: list, plan: dict) -> str:
    """The printed table: one row per entry and batch, then the ratios."""
    header = f"{'entry':<20} {'batch':>6} {'steps':>5} {'dev':>3} {'dtype':>7} {'sample-steps/s':>15} {'pos RMS':>8}"
    lines = [header + "  what differs", "-" * (len(header) + 15)]
    for r in results:
        differs = ENTRIES[r["entry"]][1].format(**plan)
        if "error" in r:
            lines.append(f"{r['entry']:<20} {r['batch']:>6}  not run: {r['error']}")
            continue
        rms = "-" if r.get("pos_rms_m") is None else f"{r['pos_rms_m']:.3f}"
        lines.append(
            f"{r['entry']:<20} {r['batch']:>6} {r['steps']:>5} {r['devices']:>3} {r['dtype']:>7} "
            f"{r['sample_steps_per_s']:>15,.0f} {rms:>8}  {differs}"
        )
    for batch, values in ratios(results).items():
        lines.append(f"\nratios at batch {batch}:")
        lines += [f"  {name:<42} {value:10.3g}" for name, value in values.items()]
    return "\n".join(lines)


def parent(args) -> int:
    """Run every entry at every batch size, print the table and write the JSON."""
    import jaxquad
    from jaxquad.app import io

    mode = "quick" if args.quick else "full"
    plan = MODES[mode]
    out_path = args.out or RESULTS / f"throughput{'_quick' if args.quick else ''}.json"
    started = datetime.datetime.now(datetime.UTC)
    load_before = _loadavg()
    tic = time.perf_counter()
    results = [
        run_entry(entry, batch, plan["numpy_steps"] if ENTRIES[entry][0] == "numpy" else plan["steps"])
        for batch in plan["batches"]
        for entry in ENTRIES
    ]
    peer = next((r for r in results if "crazyflow_version" in r), {})
    versions = {
        "jaxquad": jaxquad.__version__,
        "jax": importlib.metadata.version("jax"),
        "crazyflow": peer.get("crazyflow_version"),
        "crazyflow_jax": peer.get("jax_version"),
    }
    data = {
        **_environment("throughput", mode, started, load_before),
        "versions": versions,
        "work": f"figure-8, RK4, dt = {DT} s, float32, {DEVICES} host devices",
        "plan": {k: list(v) if isinstance(v, tuple) else v for k, v in plan.items()},
        "entries": {name: differs.format(**plan) for name, (_, differs) in ENTRIES.items()},
        "results": results,
        "ratios": {str(batch): values for batch, values in ratios(results).items()},
        "total_wall_s": time.perf_counter() - tic,
    }
    io.write_json(out_path, data)
    load = data["load_average_1_5_15min"]
    print(
        f"\nthroughput ({mode}): jaxquad {versions['jaxquad']} (jax {versions['jax']}), crazyflow "
        f"{versions['crazyflow']} (jax {versions['crazyflow_jax']}); {data['work']}; "
        f"load average (1, 5, 15 min) {load['start']} at the start, {load['end']} at the end"
    )
    print(table(results, plan))
    print(f"wrote {out_path}")
    return 1 if any("error" in r for r in results) else 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="smoke run: batch 4096 over 200 steps")
    parser.add_argument(
        "--out", type=Path, default=None, help="JSON output (default: benchmarks/results/throughput[_quick].json)"
    )
    workers = [entry for entry, (how, _) in ENTRIES.items() if how == "worker"]
    parser.add_argument("--worker", choices=workers, help=argparse.SUPPRESS)
    parser.add_argument("--batch", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--steps", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        sys.stdout.write(json.dumps(worker(args.worker, args.batch, args.steps)) + "\n")
        return 0
    return parent(args)


if __name__ == "__main__":
    sys.exit(main())
