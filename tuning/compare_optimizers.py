"""Gradient descent against CMA-ES and random search at the same wall-clock budget.

All three tune the same gains in the same unconstrained parametrisation (``jaxquad.studies.tuning``), on the
same training samples and objective, and each gets ``--budget`` seconds of wall-clock time from its
own start, compilation included. Derivative-free candidates are evaluated a population at a time in
one batched call (``vmap`` over candidates and samples), the fastest way to run them here:

* gradient: ``jaxquad.studies.tuning.tune`` (Adam, cosine schedule, clipping), its last iterate;
* CMA-ES: the ``cma`` package from the default gains with step size ``--sigma`` in u, population
  4 + 3 ln n (n tuned components), the best candidate evaluated;
* random search: gains uniform within their bounds (the default gains first), the best candidate.

Each result is then scored on the held-out validation samples with the flown switching law.
Writes OUT/comparison.json, OUT/comparison.md (the table) and OUT/comparison.png (best training
cost against wall-clock time)::

    python tuning/compare_optimizers.py --config tuning/paper/tune.toml --budget 600
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import matplotlib
import numpy as np
from jax.flatten_util import ravel_pytree

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from jaxquad.app import io
from jaxquad.config import scenario
from jaxquad.config import tuning as tune_config
from jaxquad.studies import tuning as tune

METHODS = ("gradient", "cmaes", "random")


class Trace:
    """Best training cost so far against wall-clock time, the candidate that reached it, and the
    number of objective evaluations (each over every training sample)."""

    def __init__(self):
        self.start = time.perf_counter()
        self.times, self.costs, self.best, self.evaluations = [], [], None, 0

    def add(self, costs, candidates):
        costs = np.asarray(costs, np.float64)
        self.evaluations += len(costs)
        i = int(np.nanargmin(np.where(np.isfinite(costs), costs, np.inf)))
        if self.best is None or costs[i] < self.best[0]:
            self.best = (float(costs[i]), np.asarray(candidates[i]))
        self.times.append(time.perf_counter() - self.start)
        self.costs.append(self.best[0])

    def elapsed(self):
        return time.perf_counter() - self.start


def population_cost(problem, unravel):
    """``cost(U (P, n)) -> (P,)``: the objective of P candidates over every training sample at once."""
    loss = tune.make_loss(problem.controller, problem.config, problem.bounds, problem.objective, problem.reference)
    one = lambda u: loss(unravel(u), problem.gains, problem.train.plants, problem.train.x0s)[0]
    return jax.jit(jax.vmap(one))


def run_gradient(problem, settings, budget, log):
    trace = Trace()

    def progress(record):
        trace.times.append(record["seconds"])
        trace.costs.append(min(record["loss"], trace.costs[-1] if trace.costs else math.inf))
        trace.evaluations += 1  # one objective value with its gradient
        log(f"gradient  iteration {record['iteration']:3d}  loss {record['loss']:.5g}  {record['seconds']:6.0f} s")

    training = problem._replace(validation=None)  # its last iterate, as the other methods' best
    result = tune.tune(training, settings, progress=progress, time_limit=budget)
    flat = ravel_pytree(result.final.params)[0]
    trace.best = (trace.costs[-1], np.asarray(flat))
    return trace, {"iterations": len(result.history)}


def run_cmaes(problem, budget, u0, unravel, log, sigma, seed):
    import cma

    cost = population_cost(problem, unravel)
    trace = Trace()
    strategy = cma.CMAEvolutionStrategy(np.asarray(u0, np.float64), sigma, {"seed": seed + 1, "verbose": -9})
    generations = 0
    while trace.elapsed() < budget and not strategy.stop():
        candidates = np.asarray(strategy.ask())
        costs = np.asarray(cost(jnp.asarray(candidates, u0.dtype)), np.float64)
        strategy.tell(list(candidates), list(np.where(np.isfinite(costs), costs, 1e6)))
        trace.add(costs, candidates)
        generations += 1
        log(f"cmaes     generation {generations:3d}  best {trace.best[0]:.5g}  {trace.elapsed():6.0f} s")
    return trace, {"generations": generations, "population": int(strategy.popsize)}


def run_random(problem, budget, u0, unravel, log, seed, population):
    cost = population_cost(problem, unravel)
    trace = Trace()
    rng = np.random.default_rng(seed)
    # Gains uniform within finite bounds (u = logit of a uniform fraction); a gain with no upper
    # bound is drawn log-uniformly within a factor e^3 of its default.
    params = unravel(u0)
    finite = np.asarray(
        ravel_pytree(
            {
                b.name: jax.tree.map(lambda x, b=b: jnp.full_like(x, float(math.isfinite(b.high))), params[b.name])
                for b in problem.bounds
            }
        )[0],
        bool,
    )
    rounds = 0
    while trace.elapsed() < budget:
        fraction = rng.uniform(1e-6, 1.0 - 1e-6, size=(population, u0.size))
        candidates = np.where(
            finite,
            np.log(fraction) - np.log1p(-fraction),
            np.asarray(u0) + rng.uniform(-3.0, 3.0, size=(population, u0.size)),
        )
        if rounds == 0:
            candidates[0] = np.asarray(u0)
        trace.add(np.asarray(cost(jnp.asarray(candidates, u0.dtype)), np.float64), candidates)
        rounds += 1
        log(f"random    round {rounds:3d}  best {trace.best[0]:.5g}  {trace.elapsed():6.0f} s")
    return trace, {"rounds": rounds, "population": population}


def validate(problem, flats, unravel, dtype):
    """Validation loss and mean metrics (flown law) of each flat u."""
    loss = tune.make_loss(
        problem.validation_controller, problem.validation_config, problem.bounds, problem.objective, problem.reference
    )
    evaluate = jax.jit(loss)
    out = []
    for flat in flats:
        value, metrics = evaluate(
            unravel(jnp.asarray(flat, dtype)), problem.gains, problem.validation.plants, problem.validation.x0s
        )
        out.append({"loss": float(value), **tune.mean_metrics(metrics)})
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--config",
        type=Path,
        action="append",
        default=None,
        help="scenario files with [tune] sections (repeatable; default: tuning/paper/tune.toml)",
    )
    parser.add_argument("--budget", type=float, default=600.0, help="wall-clock seconds per method")
    parser.add_argument("--out", type=Path, default=Path("tuning/results/compare"))
    parser.add_argument("--methods", default=",".join(METHODS), help="comma-separated subset of " + ", ".join(METHODS))
    parser.add_argument("--sigma", type=float, default=0.5, help="CMA-ES initial step size in u")
    parser.add_argument("--population", type=int, default=16, help="random-search candidates per batched call")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario key")
    parser.add_argument("--x64", action="store_true")
    args = parser.parse_args(argv)
    methods = args.methods.split(",")
    unknown = [m for m in methods if m not in METHODS]
    if unknown or args.budget <= 0:
        parser.error(
            f"--methods = {args.methods!r}: expected a subset of {', '.join(METHODS)}"
            if unknown
            else f"--budget = {args.budget}: expected a number > 0"
        )
    jax.config.update("jax_enable_x64", args.x64)
    doc = scenario.load(args.config or [Path(__file__).parent / "paper" / "tune.toml"], args.set)
    try:
        problem = tune_config.problem(doc, jnp.float64 if args.x64 else jnp.float32)
        settings = tune_config.settings_of(doc)
    except (scenario.ScenarioError, tune.TuneError) as err:
        print(f"compare_optimizers: error: {err}", file=sys.stderr)
        return 2
    u0, unravel = ravel_pytree(tune.to_unconstrained(problem.gains, problem.bounds))
    log = lambda line: print("  " + line, file=sys.stderr, flush=True)

    traces, details = {}, {}
    for method in methods:
        log(f"{method}: {args.budget:.0f} s")
        if method == "gradient":
            traces[method], details[method] = run_gradient(problem, settings, args.budget, log)
        elif method == "cmaes":
            traces[method], details[method] = run_cmaes(problem, args.budget, u0, unravel, log, args.sigma, args.seed)
        else:
            traces[method], details[method] = run_random(
                problem, args.budget, u0, unravel, log, args.seed, args.population
            )
    log("validating")
    default, *scores = validate(problem, [u0] + [traces[m].best[1] for m in methods], unravel, u0.dtype)
    rows = {"default gains": {"training": None, "validation": default, "evaluations": 0}}
    for method, score in zip(methods, scores):
        trace = traces[method]
        rows[method] = {
            "training": trace.best[0],
            "validation": score,
            "evaluations": trace.evaluations,
            "seconds": trace.times[-1],
            **details[method],
            "gains": tune_config.gains_tables(
                tune.to_gains(unravel(jnp.asarray(trace.best[1], u0.dtype)), problem.gains, problem.bounds), doc
            ),
        }
    table = _table(rows, args.budget)
    print(table)
    args.out.mkdir(parents=True, exist_ok=True)
    io.write_json(
        args.out / "comparison.json",
        {
            "budget_s": args.budget,
            "rows": rows,
            "traces": {m: {"t": t.times, "best": t.costs} for m, t in traces.items()},
        },
    )
    with io.atomic_path(args.out / "comparison.md") as tmp:
        tmp.write_text(table + "\n")
    _figure(traces, args.budget, args.out / "comparison.png")
    return 0


def _table(rows: dict, budget: float) -> str:
    lines = [
        f"Budget {budget:.0f} s of wall-clock per method (compilation included).",
        "",
        "| method | objective evaluations | training cost | validation cost | validation position RMS "
        "(window) [m] | position RMS (run) [m] | thrust RMS [N] | torque RMS [N m] | diverged |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, row in rows.items():
        v = row["validation"]
        training = "-" if row["training"] is None else f"{row['training']:.4f}"
        lines.append(
            f"| {name} | {row['evaluations']} | {training} | {v['loss']:.4f} | {v['pos_rms_window']:.4f} | "
            f"{v['pos_rms']:.4f} | {v['thrust_rms']:.2f} | {v['torque_rms']:.3f} | {v['diverged']} |"
        )
    return "\n".join(lines)


def _figure(traces: dict, budget: float, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(8, 4.5), constrained_layout=True)
    for method, trace in traces.items():
        ax.step(trace.times, trace.costs, where="post", label=method)
    ax.axvline(budget, color="k", lw=0.8, ls=":")
    ax.set_yscale("log")
    ax.set_xlabel("wall-clock time [s] (compilation included)")
    ax.set_ylabel("best training cost so far")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    with io.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
