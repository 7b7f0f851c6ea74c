"""Cost of a gain gradient through the batched closed loop: reverse mode against forward mode.

    python benchmarks/gradients.py [--quick] [--out benchmarks/results/gradients.json]

The problem is the paper tuning study (``tuning/paper/tune.toml``: its tuned gains, objective and
64 training samples, RK4 at its training step of 10 ms, float32). Each case runs in its own
subprocess (this script re-invoked with ``--worker``), so that its peak resident memory
(``ru_maxrss``, compilation included) is its own. Per case:

* ``loss``: the objective alone (one batched forward simulation), the unit of the ratios;
* ``reverse``: ``jax.value_and_grad`` through the checkpointed scan, of the loss with a copy of the
  gains per sample (``tune.make_loss(..., gains_per_sample=True)``, as the tuning methods take it);
* ``forward``: one ``jax.jvp`` per tuned component, vmapped (``tune.make_gradient(..., "forward")``);
* ``forward_k3``: the same over three of the gains (``gamma1``, ``mu1``, ``lambda``: 3 components);

each with its compile time, best-of-N run time after compilation, the time relative to the loss,
XLA's memory analysis of the compiled program (arguments, outputs, temporaries) and the process
peak RSS (for a gradient case, with the loss compiled next to it). A gradient case's process also
compiles the loss and times the two in turn, and its ratio is to that loss: on this shared machine
a program's time can drift by up to 2x between runs minutes apart, and timed in turn the loss and
the gradient meet the same machine.
A last case takes a reverse-mode gradient over 100 s x 64 samples alone (the issue's memory target:
below 4 GiB). ``--quick`` shortens every horizon tenfold (a smoke run).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from simulate import _environment, _loadavg, _log, _source_fingerprint

RESULTS = Path(__file__).resolve().parent / "results"
CONFIG = Path(__file__).resolve().parent.parent / "tuning" / "paper" / "tune.toml"
MEMORY_TARGET_GIB = 4.0
REVERSE_TARGET = 5.0  # a reverse-mode gradient costs at most this many losses, and compiles in under
REVERSE_COMPILE_TARGET_S = 30.0  # this; forward mode over k components at most 1 + k/2 losses
# case: (gradient mode or None for the loss alone, horizon [s], repeats, the study's tuned gains kept (None: all),
# whether the loss is timed in turn with it)
CASES = {
    "loss": (None, 30.0, 5, None, False),
    "reverse": ("reverse", 30.0, 5, None, True),
    "forward": ("forward", 30.0, 5, None, True),
    "forward_k3": ("forward", 30.0, 5, ("gamma1", "mu1", "lambda"), True),
    "reverse_100s": ("reverse", 100.0, 1, None, False),
}


def worker(case: str, quick: bool) -> dict:
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_compilation_cache_dir", None)
    from jaxquad.config import files, scenario
    from jaxquad.config import tune_plan as tune_config
    from jaxquad.studies import tuning as tune

    mode, horizon, repeats, kept, paired = CASES[case]
    horizon = horizon / 10 if quick else horizon
    given = files.merged(CONFIG, [f"tune.train.duration={horizon}"])
    if kept is not None:
        given["tune"]["bounds"] = {key: given["tune"]["bounds"][key] for key in kept}
    problem = tune_config.plan(scenario.validate(given), jnp.float32).problem
    built = (problem.controller, problem.config, problem.bounds, problem.objective, problem.reference)
    loss = tune.make_loss(*built, gains_per_sample=mode == "reverse")
    params = tune.to_unconstrained(problem.gains, problem.bounds)
    fn = loss if mode is None else tune.make_gradient(loss, params, mode)
    args = (params, problem.gains, problem.train.plants, problem.train.x0s)
    tic = time.perf_counter()
    compiled = jax.jit(fn).lower(*args).compile()
    compile_s = time.perf_counter() - tic
    memory = compiled.memory_analysis()
    programs = {"run": compiled}
    if paired:
        programs["loss"] = jax.jit(tune.make_loss(*built)).lower(*args).compile()
        jax.block_until_ready(programs["loss"](*args))
    times: dict[str, list[float]] = {name: [] for name in programs}
    for _ in range(repeats):
        for name, program in programs.items():
            tic = time.perf_counter()
            jax.block_until_ready(program(*args))
            times[name].append(time.perf_counter() - tic)
    n_samples = problem.train.x0s.pos.x.shape[0]
    paired_loss = {"loss_run_s": min(times["loss"]), "loss_runs_s": times["loss"]} if paired else {}
    return {
        "case": case,
        "mode": mode,
        "horizon_s": horizon,
        "dt_s": problem.config.dt,
        "samples": n_samples,
        "tuned_components": int(sum(leaf.size for leaf in jax.tree.leaves(params))),
        "compile_s": compile_s,
        "run_s": min(times["run"]),
        "runs_s": times["run"],
        **paired_loss,
        "xla_memory_bytes": None
        if memory is None
        else {
            "arguments": memory.argument_size_in_bytes,
            "outputs": memory.output_size_in_bytes,
            "temporaries": memory.temp_size_in_bytes,
        },
        "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
        "source": _source_fingerprint(),
    }


def _run_worker(case: str, quick: bool) -> dict:
    """Case ``case`` in its own process, with jaxquad's XLA flags (``jaxquad.sim.xla_flags``)."""
    from jaxquad.sim import xla_flags

    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", case] + (["--quick"] if quick else [])
    env = dict(os.environ)
    xla_flags.configure(env)
    proc = subprocess.run(cmd, stdout=subprocess.PIPE, text=True, env=env)
    if proc.returncode != 0:
        return {"case": case, "error": f"worker exited with status {proc.returncode}"}
    return json.loads(proc.stdout.strip().splitlines()[-1])


def _ratio(results: dict, case: str):
    """Case ``case``'s time in losses: against the loss timed in turn in its own process where it was,
    else against the ``loss`` case; None at another horizon or after an error."""
    r, loss = results[case], results["loss"]
    if "error" in r or "error" in loss or r["horizon_s"] != loss["horizon_s"]:
        return None
    return r["run_s"] / r.get("loss_run_s", loss["run_s"])


def _table(results: dict) -> str:
    lines = [
        "| case | horizon x samples | tuned | compile [s] | run [s] | / loss | XLA temporaries [MiB] | "
        "peak RSS [GiB] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for case, r in results.items():
        if "error" in r:
            lines.append(f"| {case} | {r['error']} |")
            continue
        temp = r["xla_memory_bytes"]["temporaries"] / 2**20 if r["xla_memory_bytes"] else float("nan")
        ratio = _ratio(results, case)
        ratio = "-" if ratio is None else f"{ratio:.2f}"
        lines.append(
            f"| {case} | {r['horizon_s']:g} s x {r['samples']} | {r['tuned_components']} | "
            f"{r['compile_s']:.1f} | {r['run_s']:.2f} | {ratio} | {temp:.1f} | "
            f"{r['peak_rss_bytes'] / 2**30:.2f} |"
        )
    return "\n".join(lines)


def _targets(results: dict) -> dict:
    """The cost targets of each gradient case at the loss's horizon: ``lines`` to print and ``met``
    (case: whether its time ratio, and for reverse mode its compile time, meets the target)."""
    lines, met = [], {}
    for case, r in results.items():
        ratio = _ratio(results, case)
        if r.get("mode") is None or ratio is None:
            continue
        if r["mode"] == "reverse":
            met[case] = ratio <= REVERSE_TARGET and r["compile_s"] < REVERSE_COMPILE_TARGET_S
            compile_s = f"compile {r['compile_s']:.1f} s (target < {REVERSE_COMPILE_TARGET_S:g} s)"
            wanted = f"target <= {REVERSE_TARGET:g}, {compile_s}"
        else:
            bound = 1 + r["tuned_components"] / 2
            met[case] = ratio <= bound
            wanted = f"target <= 1 + k/2 = {bound:g} for k = {r['tuned_components']}"
        lines.append(f"{case}: {ratio:.2f} losses ({wanted}): {'met' if met[case] else 'not met'}")
    return {"lines": lines, "met": met}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="horizons / 10 (a smoke run)")
    parser.add_argument(
        "--out",
        type=Path,
        default=None,
        help="JSON output (default: benchmarks/results/gradients.json, or gradients_quick.json with --quick)",
    )
    parser.add_argument("--worker", choices=tuple(CASES), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        sys.stdout.write(json.dumps(worker(args.worker, args.quick)) + "\n")
        return 0
    started, load_before = datetime.datetime.now(datetime.UTC), _loadavg()
    results = {}
    for case in CASES:
        _log(f"gradients: {case} ...")
        results[case] = _run_worker(case, args.quick)
    table = _table(results)
    print(table)
    big = results["reverse_100s"]
    verdict = ("error" not in big) and big["peak_rss_bytes"] / 2**30 < MEMORY_TARGET_GIB
    print(
        f"\nreverse-mode gradient over {big.get('horizon_s')} s x {big.get('samples')} samples: peak RSS "
        f"{big.get('peak_rss_bytes', float('nan')) / 2**30:.2f} GiB (target < {MEMORY_TARGET_GIB} GiB: "
        f"{'met' if verdict else 'not met'})"
    )
    targets = _targets(results)
    for line in targets["lines"]:
        print(line)
    from jaxquad.app import io

    mode = "quick" if args.quick else "full"
    out = args.out or RESULTS / ("gradients_quick.json" if args.quick else "gradients.json")
    io.write_json(
        out,
        {
            **_environment("gradients", mode, started, load_before),
            "results": results,
            "ratios_to_loss": {c: ratio for c in results if (ratio := _ratio(results, c)) is not None},
            "targets": targets["met"],
            "memory_target_gib": MEMORY_TARGET_GIB,
            "memory_target_met": verdict,
            "table": table,
        },
    )
    _log(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
