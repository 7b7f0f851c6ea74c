"""The tuning methods against each other at the same wall-clock budget (issue 14, item 5).

Each method (``tune.method``: by default the line search, the hybrid, CMA-ES and random search) tunes
each study (``--config``: by default ``tuning/{paper,crazyflie,lee434}/tune.toml``) for ``--budget``
seconds of wall-clock time from its own start, compilation included, once per seed (``--seeds``;
the seed draws the population methods' candidates and the line search's first step is the same).
Each run is a process of its own on one core (``--parallel`` at a time, pinned with ``taskset``
where there is one, ``XLA_FLAGS=--xla_force_host_platform_device_count=1``), with the persistent
compilation cache (``JAX_COMPILATION_CACHE_DIR``, default ``build/jax-cache``). A run keeps its
best-so-far training iterate at 25 %, 50 % and 100 % of the budget and scores those three on the
held-out validation samples with the flown law afterwards (not charged to the budget). A method is
``gradient_based`` when its runs spend at least half the budget on gradient steps (measured: the
iterations whose record says ``gradient``).

Where a gradient method stopped, its last iterate is the stall point: there the run also records the
landscape of ``tune.diagnose`` (``studies.tuning.landscape``: a line scan along −g over ±4 learning
rates, its jump ratio, the per-sample gradients' cosines) and the loss at tiny steps along −g
(``STALL_STEPS`` learning rates), which tells a slow descent (the loss still falls along −g) from a
stuck one (it rises even for tiny steps: a staircase), also not charged to the budget. Writes::

    OUT/summary.json   {"studies": {NAME: {"budget_s", "objective", "methods": {METHOD: {"gradient_based",
                        "validation_cost" [per seed], "median", "diverged" [per seed],
                        "curve" [[t, median cost], ...]}}, "winner", "ties",
                        "default_gains": {"validation_cost", "diverged"}}}}
    OUT/summary.md     the table;  OUT/NAME.png  median validation cost against wall-clock

``winner`` is the method of the lowest median, ``ties`` the methods it does not beat beyond the seed
spread (``tied``: their seeds' ranges overlap; ``[winner]`` alone where it wins).
    OUT/runs/NAME-METHOD-SEED.json  each run (its marks, costs, stall landscape and last iterate's gains)

    python tuning/compare_optimizers.py --budget 120 --seeds 3 --parallel 2

``--summary-only`` runs nothing and rebuilds the summary and figures from the runs in ``OUT/runs``
(those of the same studies, methods and seeds).
"""

from __future__ import annotations

import argparse
import dataclasses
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

HERE = Path(__file__).resolve().parent
STUDIES = [HERE / name / "tune.toml" for name in ("paper", "crazyflie", "lee434")]
METHODS = ("line_search", "hybrid", "cmaes", "random")
FRACTIONS = (0.25, 0.5, 1.0)  # of the budget: the iterates that are validated
STALL_STEPS = (1e-4, 1e-3, 1e-2)  # tiny steps along −g at the stall point [learning rates]


def layers(config: Path) -> list:
    """The scenario files of a study: its tune.toml laid over the library scenario its directory is
    named after (``tuning/crazyflie/tune.toml`` over ``crazyflie``), as ``jaxquad tune --config NAME
    --config FILE`` does; the file alone where no such scenario exists."""
    from jaxquad.config import files

    name = config.parent.name
    return [name, config] if name in files.builtin_names() else [config]


def run_one(config: Path, method: str, seed: int, budget: float, sets: list, x64: bool, out: Path) -> None:
    """One tuning run (module docstring) in this process; writes its JSON to ``out``."""
    from jaxquad.sim import xla_flags

    xla_flags.configure()
    import jax

    jax.config.update("jax_compilation_cache_dir", os.environ["JAX_COMPILATION_CACHE_DIR"])
    jax.config.update("jax_enable_x64", x64)
    import jax.numpy as jnp
    import numpy as np
    from jax.flatten_util import ravel_pytree

    from jaxquad.app import io
    from jaxquad.config import scenario
    from jaxquad.config import tune_plan as tune_config
    from jaxquad.controllers import gains as gain_paths
    from jaxquad.studies import tuning as tune
    from jaxquad.studies.tuning import candidates

    doc = scenario.load(layers(config), sets)
    problem = tune_config.plan(doc, jnp.float64 if x64 else jnp.float32).problem
    settings = dataclasses.replace(
        tune_config.optimizer_settings(doc), method=method, seed=seed, iterations=10**6, checkpoint_every=10**6
    )
    to_flat = lambda gains: ravel_pytree(tune.to_unconstrained(gains, problem.bounds))[0]
    u0, unravel = ravel_pytree(tune.to_unconstrained(problem.gains, problem.bounds))
    trace = {"current": u0, "best": (float("inf"), u0), "points": [], "gradient_s": 0.0, "last_s": 0.0, "gains": {}}

    def progress(record):
        # A gradient record's loss is that of the iterate it started from; a population's best so
        # far is that of the iterate it ends with.
        tuned = problem.gains
        for bound in problem.bounds:
            tuned = gain_paths.replace(tuned, bound.path, jnp.asarray(record["gains"][bound.name], u0.dtype))
        after = to_flat(tuned)
        cost, point = (record["best_so_far"], after) if "best_so_far" in record else (record["loss"], trace["current"])
        if cost < trace["best"][0]:
            trace["best"] = (cost, point)
        trace["current"], trace["gains"] = after, record["gains"]
        trace["gradient_s"] += (record["seconds"] - trace["last_s"]) * record["gradient"]
        trace["last_s"] = record["seconds"]
        trace["points"].append((record["seconds"], *trace["best"]))

    result = tune.tune(problem._replace(validation=None), settings, progress=progress, time_limit=budget)
    marks = [fraction * budget for fraction in FRACTIONS]
    chosen = [next((p for p in reversed(trace["points"]) if p[0] <= t), (0.0, None, u0)) for t in marks]
    evaluate = jax.jit(candidates.many(candidates.validation_loss(problem), unravel))
    validation = problem.validation
    values, metrics = evaluate(jnp.stack([p[2] for p in chosen]), problem.gains, validation.plants, validation.x0s)
    stall = None
    if method in (*tune.GRADIENT_METHODS, "hybrid"):
        stall = _stall(problem, unravel, trace["current"], settings.learning_rate)
    io.write_json(
        out,
        {
            "stall": stall,
            "last_gains": trace["gains"],
            "objective": dataclasses.asdict(problem.objective),
            "times": marks,
            "training_cost": [p[1] for p in chosen],
            "validation_cost": np.asarray(values, np.float64).tolist(),
            "diverged": np.sum(np.asarray(metrics.diverged), axis=1).tolist(),
            "gradient_fraction": trace["gradient_s"] / max(trace["last_s"], 1e-9),
            "iterations": len(result.history),
            "seconds": trace["last_s"],
        },
    )


def default_cost(config: Path, sets: list, x64: bool) -> dict:
    """The study's default gains scored as each run's iterates are: ``{"validation_cost", "diverged"}``
    on its validation samples, flown law (in this process)."""
    import jax
    import jax.numpy as jnp
    import numpy as np
    from jax.flatten_util import ravel_pytree

    from jaxquad.config import scenario
    from jaxquad.config import tune_plan as tune_config
    from jaxquad.studies import tuning as tune
    from jaxquad.studies.tuning import candidates

    problem = tune_config.plan(scenario.load(layers(config), sets), jnp.float64 if x64 else jnp.float32).problem
    u0, unravel = ravel_pytree(tune.to_unconstrained(problem.gains, problem.bounds))
    evaluate = jax.jit(candidates.many(candidates.validation_loss(problem), unravel))
    values, metrics = evaluate(u0[None], problem.gains, problem.validation.plants, problem.validation.x0s)
    return {"validation_cost": float(values[0]), "diverged": int(np.sum(np.asarray(metrics.diverged)))}


def _stall(problem, unravel, u, learning_rate: float) -> dict:
    """The landscape at the last iterate ``u`` (flat, unconstrained) of a gradient method (module docstring)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from jaxquad.studies import tuning as tune
    from jaxquad.studies.tuning import candidates

    at_stall = problem._replace(gains=tune.to_gains(unravel(u), problem.gains, problem.bounds))
    found = tune.landscape(at_stall, learning_rate * tune.SCAN)
    direction = candidates.descent_direction(jnp.asarray(found.gradient))
    tiny = learning_rate * jnp.asarray(STALL_STEPS, u.dtype)
    scan = jax.jit(candidates.many(candidates.training_loss(at_stall), unravel))
    losses, _ = scan(u[None, :] + tiny[:, None] * direction[None, :], at_stall.gains, *at_stall.train)
    return {**found.summary(), "tiny_steps": np.asarray(tiny).tolist(), "tiny_losses": np.asarray(losses).tolist()}


def stall_summary(stall: dict) -> dict:
    """What a stall point's landscape (``_stall``) says, in scalars: along −g (α ≥ 0) the scan's
    largest |ΔL| over its median (``descent_jump_ratio``: a jump when far above ~3), the most training
    samples diverged there, the drop of the loss at each tiny step over the drop ‖g‖ α that the
    gradient predicts (``tiny_drop_ratios``: 1 where the loss is smooth at that scale, ≤ 0 on a
    staircase or below the loss's round-off), and the step of the scan's minimum; the whole scan's
    jump ratio (uphill too); the per-sample gradients' median cosine to g, the halves' cosine, ‖g‖
    and the largest sample's share of Σ‖G_i‖ (few samples steer when large)."""
    import numpy as np

    steps, losses = np.asarray(stall["steps"]), np.asarray(stall["losses"], np.float64)
    descent = steps >= 0.0
    differences = np.abs(np.diff(losses[descent]))
    norms = np.linalg.norm(np.asarray(stall["sample_gradients"]), axis=1)
    at_zero = float(losses[steps == 0.0][0])
    return {
        "descent_jump_ratio": float(differences.max() / max(np.median(differences), 1e-300)),
        "descent_diverged": int(np.max(np.asarray(stall["diverged"])[descent])),
        "tiny_drop_ratios": [
            (at_zero - loss) / (stall["gradient_norm"] * step)
            for step, loss in zip(stall["tiny_steps"], stall["tiny_losses"], strict=True)
        ],
        "scan_minimum_step": float(steps[int(np.argmin(losses))]),
        "jump_ratio": float(stall["jump_ratio"]),
        "median_cosine": float(np.median(stall["cosines"])),
        "half_cosine": float(stall["half_cosine"]),
        "gradient_norm": float(stall["gradient_norm"]),
        "largest_sample_share": float(norms.max() / max(norms.sum(), 1e-300)),
    }


def _launch(args, jobs: list) -> None:
    """Run ``jobs`` ((config, method, seed, path)) as ``--parallel`` worker processes at a time, one core each."""
    cores: Queue = Queue()
    for core in range(args.parallel):
        cores.put(core % (os.cpu_count() or 1))
    env = dict(os.environ)
    env["XLA_FLAGS"] = (env.get("XLA_FLAGS", "") + " --xla_force_host_platform_device_count=1").strip()
    env.setdefault("JAX_COMPILATION_CACHE_DIR", str(HERE.parent / "build" / "jax-cache"))
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(HERE.parent), env.get("PYTHONPATH")]))

    def one(job):
        config, method, seed, path = job
        core = cores.get()
        pin = ["taskset", "-c", str(core)] if shutil.which("taskset") and args.parallel > 1 else []
        command = [*pin, sys.executable, __file__, "--worker", str(config), method, str(seed), str(path)]
        command += ["--budget", str(args.budget), *(f"--set={s}" for s in args.set), *(["--x64"] if args.x64 else [])]
        tic = time.perf_counter()
        done = subprocess.run(command, env=env, capture_output=True, text=True)
        cores.put(core)
        status = "done" if done.returncode == 0 else f"failed: {done.stderr.strip().splitlines()[-1:]}"
        print(f"  {path.stem}: {status} in {time.perf_counter() - tic:.0f} s", file=sys.stderr, flush=True)

    with ThreadPoolExecutor(args.parallel) as pool:
        list(pool.map(one, jobs))


def summarise(runs: dict, budget: float) -> dict:
    """summary.json's study entry from ``{method: [run JSON per seed]}`` (module docstring)."""
    methods = {}
    for method, seeds in runs.items():
        final = [run["validation_cost"][-1] for run in seeds]
        curve = [
            [t, statistics.median(run["validation_cost"][i] for run in seeds)] for i, t in enumerate(seeds[0]["times"])
        ]
        methods[method] = {
            "gradient_based": statistics.median(run["gradient_fraction"] for run in seeds) >= 0.5,
            "validation_cost": final,
            "median": statistics.median(final),
            "diverged": [run["diverged"][-1] for run in seeds],
            "curve": curve,
            "iterations": [run["iterations"] for run in seeds],
            "stall": [stall_summary(run["stall"]) for run in seeds if run.get("stall")],
        }
    objective = next(iter(runs.values()))[0]["objective"]
    winner = min(methods, key=lambda m: methods[m]["median"])
    return {
        "budget_s": budget,
        "objective": objective,
        "methods": methods,
        "winner": winner,
        "ties": tied(methods, winner),
    }


def tied(methods: dict, winner: str) -> list:
    """The methods (``winner`` first) whose seeds' range [min, max] of validation cost overlaps the
    winner's: those the winner does not beat beyond the seed spread. ``[winner]`` alone where it
    does: its worst seed is below every other method's best."""
    low = lambda m: min(methods[m]["validation_cost"])
    high = lambda m: max(methods[m]["validation_cost"])
    return [winner, *(m for m in methods if m != winner and low(m) <= high(winner))]


def _table(summary: dict) -> str:
    lines = []
    for name, study in summary["studies"].items():
        lines += [
            f"### {name} ({study['budget_s']:.0f} s per run, compilation included; {_verdict(study)})",
            "",
            "| method | gradient-based | median validation cost | per seed | diverged (validation) | iterations |",
            "|---|---|---|---|---|---|",
        ]
        if "default_gains" in study:
            default = study["default_gains"]
            lines.append(f"| (default gains) | | {default['validation_cost']:.4f} | | {default['diverged']} | |")
        for method, row in study["methods"].items():
            seeds = ", ".join(f"{c:.4f}" for c in row["validation_cost"])
            lines.append(
                f"| {method} | {'yes' if row['gradient_based'] else 'no'} | {row['median']:.4f} | {seeds} | "
                f"{', '.join(map(str, row['diverged']))} | {', '.join(map(str, row['iterations']))} |"
            )
        stalls = [(method, stall) for method, row in study["methods"].items() for stall in row["stall"]]
        if stalls:
            lines += [
                "",
                "At the stall point (last iterate) of each gradient run:",
                "",
                "| method | jump ratio along −g | diverged along −g | drop / ‖g‖α at tiny α | scan minimum at α | "
                "jump ratio, whole scan | median cosine | halves' cosine | ‖g‖ | largest sample's share |",
                "|---|---|---|---|---|---|---|---|---|---|",
            ]
            lines += [
                f"| {method} | {st['descent_jump_ratio']:.3g} | {st['descent_diverged']} | "
                f"{', '.join(f'{r:.2f}' for r in st['tiny_drop_ratios'])} | {st['scan_minimum_step']:.3g} | "
                f"{st['jump_ratio']:.3g} | {st['median_cosine']:.3f} | {st['half_cosine']:.3f} | "
                f"{st['gradient_norm']:.3g} | {st['largest_sample_share']:.2f} |"
                for method, st in stalls
            ]
        lines.append("")
    return "\n".join(lines)


def _verdict(study: dict) -> str:
    """``winner: M`` where it wins beyond the seed spread (``tied``), else ``tie: M1, M2`` (lowest median first)."""
    ties = study.get("ties", [study["winner"]])
    return f"winner: {ties[0]}" if len(ties) == 1 else f"tie: {', '.join(ties)}"


def _figure(name: str, study: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxquad.app import io

    fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
    for method, row in study["methods"].items():
        t, cost = zip(*row["curve"], strict=True)
        ax.plot(t, cost, "o-", label=method + (" (gradient)" if row["gradient_based"] else ""))
    ax.set_yscale("log")
    ax.set_xlabel("wall-clock time [s] (compilation included)")
    ax.set_ylabel("median validation cost [-] (best training iterate so far)")
    ax.set_title(f"{name}: {study['budget_s']:.0f} s per run")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    with io.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--config", type=Path, action="append", default=None, help="a study's tune.toml (repeatable)")
    parser.add_argument("--budget", type=float, default=300.0, help="wall-clock seconds per run")
    parser.add_argument("--seeds", type=int, default=3, help="runs per method and study (seeds 0 … n-1)")
    parser.add_argument("--methods", default=",".join(METHODS), help="comma-separated tune.method values")
    parser.add_argument("--parallel", type=int, default=2, help="runs side by side, one core each")
    parser.add_argument("--out", type=Path, default=HERE.parent / "runs" / "tuning" / "compare")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario key")
    parser.add_argument("--x64", action="store_true")
    parser.add_argument(
        "--summary-only", action="store_true", help="run nothing: rebuild the summary and figures from OUT/runs"
    )
    parser.add_argument("--worker", nargs=4, metavar=("CONFIG", "METHOD", "SEED", "JSON"), help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        config, method, seed, out = args.worker
        run_one(Path(config), method, int(seed), args.budget, args.set, args.x64, Path(out))
        return 0
    from jaxquad.sim import xla_flags

    xla_flags.configure()  # as the workers do, before this process's own JAX work (default_cost)
    import jax

    jax.config.update("jax_enable_x64", args.x64)
    from jaxquad.studies.tuning import METHODS as ACCEPTED

    methods = args.methods.split(",")
    problems = [
        (
            f"--methods = {args.methods!r}",
            f"a comma-separated subset of {', '.join(ACCEPTED)}",
            set(methods) - set(ACCEPTED),
        ),
        (f"--budget = {args.budget}", "a number > 0", args.budget <= 0),
        (f"--seeds = {args.seeds}", "an integer >= 1", args.seeds < 1),
        (f"--parallel = {args.parallel}", "an integer >= 1", args.parallel < 1),
    ]
    for shown, accepted, bad in problems:
        if bad:
            parser.error(f"{shown}: expected {accepted}")
    configs = args.config or STUDIES
    _check(configs, args.set, parser)
    runs_dir = args.out / "runs"
    runs_dir.mkdir(parents=True, exist_ok=True)
    jobs = [
        (config, method, seed, runs_dir / f"{config.parent.name}-{method}-{seed}.json")
        for config in configs
        for seed in range(args.seeds)
        for method in methods
    ]
    if not args.summary_only:
        hours = len(jobs) * (args.budget + 60) / args.parallel / 3600
        print(f"compare_optimizers: {len(jobs)} runs of {args.budget:.0f} s, about {hours:.1f} h", file=sys.stderr)
        _launch(args, jobs)
    summary: dict = {"studies": {}}
    for config in configs:
        name = config.parent.name
        found = {
            m: [json.loads(p.read_text()) for *_, p in jobs if p.exists() and p.stem.startswith(f"{name}-{m}-")]
            for m in methods
        }
        found = {m: seeds for m, seeds in found.items() if seeds}
        if found:
            summary["studies"][name] = summarise(found, args.budget)
            summary["studies"][name]["default_gains"] = default_cost(config, args.set, args.x64)
            _figure(name, summary["studies"][name], args.out / f"{name}.png")
    from jaxquad.app import io

    io.write_json(args.out / "summary.json", summary)
    table = _table(summary)
    with io.atomic_path(args.out / "summary.md") as tmp:
        tmp.write_text(table + "\n")
    print(table)
    return 0


def _check(configs: list, sets: list, parser) -> None:
    """Refuse, in one line, a study file that does not load or whose [tune] sections are not accepted."""
    from jaxquad.config import scenario
    from jaxquad.config import tune_plan as tune_config
    from jaxquad.studies import tuning as tune

    for config in configs:
        try:
            tune_config.check(scenario.load(layers(config), sets))
        except (scenario.ScenarioError, tune.TuneError) as err:
            parser.error(f"{config}: {err}")


if __name__ == "__main__":
    sys.exit(main())
