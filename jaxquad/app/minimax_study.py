"""Minimax tuning of a scenario: what ``jaxquad tune`` runs when ``tune.adversary.rounds`` > 0, and its
files beside those of every tuning run (``app.tune_study``).

``studies.minimax.minimax`` alternates worst-case searches of the ``[worst_case]`` sections against the
current gains with gain iterations on the training samples and the worst cases found so far. This
module keeps:

* ``rounds.pkl``: the rounds done (``studies.minimax.State``) with the run's identity, after every
  round (``app.worst_case_study.Checkpoints``): ``--resume`` continues after the last round done;
* ``summary.json``: for the default and the tuned gains, the worst case that ``tune.adversary.searches``
  fresh searches find (seeds ``worst_case.seed`` + 0, 1, …; each with the ``[worst_case]`` method and
  Budget, the programs compiled once per set of gains, in its first search) — ``worst``, their median,
  and each seed's — and the validation Monte Carlo study under the flown law — ``mc_median``, the
  median over the validation samples of the tuning objective's per-sample cost, ``mc_pos_rms_median``
  [m] and ``diverged`` of ``samples`` — then each round's search (``rounds``);
* ``minimax.png``: the worst case of each round's gains and of the fresh searches, and the validation
  samples' costs (``minimax_figure``).
"""

from __future__ import annotations

import dataclasses
import statistics as stats
from collections.abc import Callable
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from matplotlib.ticker import MaxNLocator

from jaxquad.app import io, plotting
from jaxquad.app.plotting import _subplots, _title
from jaxquad.app.run_dir import PROGRESS
from jaxquad.app.worst_case_study import Checkpoints
from jaxquad.config import tune_plan as tune_config
from jaxquad.studies import minimax, statistics
from jaxquad.studies import tuning as tune
from jaxquad.studies import worst_case as wc

__all__ = ["ROUNDS", "checkpoints", "fresh_searches", "minimax_figure", "rounds", "summary"]

ROUNDS = PROGRESS["tune"][1]  # the rounds' checkpoint in the output directory


def checkpoints(plan: tune_config.Plan, out_dir) -> Checkpoints:
    """The rounds' checkpoint of ``plan`` in ``out_dir``."""
    return Checkpoints(Path(out_dir) / ROUNDS, plan.identity, minimax.State)


def _adversary(plan: tune_config.Plan) -> minimax.Adversary:
    adversary = plan.scenario.tune.adversary
    return minimax.Adversary(rounds=adversary.rounds, slots=adversary.slots)


def rounds(
    plan: tune_config.Plan,
    out_dir,
    resume: bool = False,
    progress: Callable | None = None,
    searching: minimax.Searching | None = None,
) -> tuple:
    """Run the rounds of minimax tuning (``studies.minimax``) from the checkpoint in ``out_dir``
    (``resume``), checkpointing after each; ``(State, tuned gains)``. The rounds' searches take the
    seeds after those of the fresh searches (``tune.adversary.searches``)."""
    search = plan.search
    assert search is not None, "a Plan of tune.adversary.rounds > 0"
    store = checkpoints(plan, out_dir)
    state = store.load() if resume else None
    seeded = dataclasses.replace(search.settings, seed=search.settings.seed + plan.scenario.tune.adversary.searches)
    return minimax.minimax(
        plan.problem,
        plan.settings,
        search.problem,
        seeded,
        search.budget,
        _adversary(plan),
        jnp.dtype(plan.dtype),
        state=state,
        searching=searching,
        progress=progress,
        checkpoint=store.save,
    )


def fresh_searches(plan: tune_config.Plan, gains, label: str, searching: minimax.Searching | None = None) -> list:
    """The worst cases (``worst_case.Found``) of ``tune.adversary.searches`` fresh searches of ``gains``
    (module docstring). A seed changes only a search's starting points, so the seeds share programs:
    they compile in the first."""
    search = plan.search
    assert search is not None, "a Plan of tune.adversary.rounds > 0"
    problem = minimax.searched(search.problem, gains, plan.problem.bounds)
    compiled: dict = {}
    compiler = lambda fun, name: compiled.setdefault(name, jax.jit(fun))
    found = []
    for i in range(plan.scenario.tune.adversary.searches):
        settings = dataclasses.replace(search.settings, seed=search.settings.seed + i)
        told = None if searching is None else lambda method, state, i=i: searching(f"{label} seed {i}", method, state)
        made = wc.make(problem, settings, jnp.dtype(plan.dtype), compiler)
        found.append(wc.run(made, search.budget, progress=told))
    return found


def _validated(columns: dict, objective: tune.Objective) -> dict:
    """The validation study's per-sample costs (``tune.sample_costs``) and counts."""
    metrics = statistics.batched_metrics(columns)
    costs = np.asarray(tune.sample_costs(metrics, objective), np.float64)
    diverged = np.asarray(metrics.diverged, bool)
    position = np.asarray(metrics.pos_rms, np.float64)[~diverged]
    return {
        "mc_median": float(np.median(costs)),
        "mc_pos_rms_median": float(np.median(position)) if position.size else float("nan"),
        "diverged": int(diverged.sum()),
        "samples": int(diverged.size),
        "costs": costs,
    }


def summary(plan: tune_config.Plan, state: minimax.State, found: dict, validated: dict) -> dict:
    """``summary.json`` (module docstring) from the rounds' State, the fresh searches ``found``
    (``{"default": [Found], "tuned": [Found]}``) and the validation studies' ``_validated`` (the same keys)."""
    search = plan.search
    assert search is not None, "a Plan of tune.adversary.rounds > 0"
    out: dict = {
        "objective": search.problem.objective,
        "mc_cost": "tuning objective per validation sample (tune.objective), flown law",
        "method": search.settings.method,
        "budget_s": search.budget.seconds,
        "budget_iterations": search.budget.iterations,
        "dims": search.problem.box.dims,
        "channels": search.problem.box.labels(),
    }
    for label in ("default", "tuned"):
        costs = [f.cost for f in found[label]]
        out[label] = {
            "worst": stats.median(costs),
            "worst_seeds": costs,
            "worst_diverged": sum(f.diverged for f in found[label]),
            "seeds": [search.settings.seed + i for i in range(len(costs))],
            **{key: value for key, value in validated[label].items() if key != "costs"},
        }
    out["worst_ratio"] = out["tuned"]["worst"] / out["default"]["worst"]
    out["mc_median_ratio"] = out["tuned"]["mc_median"] / out["default"]["mc_median"]
    out["rounds"] = list(state.searches)
    return out


def minimax_figure(result: dict, costs: dict, title: str = ""):
    """Left: the worst case [objective's unit] that each round's search found against the gains at its
    start, and the fresh searches' of the default and the tuned gains (dots: seeds; line: their median).
    Right: the empirical CDF of the validation samples' costs under the default and the tuned gains."""
    fig, (worst, ecdf) = _subplots(1, 2, figsize=(12, 4.4))
    found = [r["worst_cost"] for r in result["rounds"]]
    worst.plot(range(1, len(found) + 1), found, "k^-", lw=1.2, label="each round's search, its starting gains")
    for colour, label in (("C0", "default"), ("C1", "tuned")):
        seeds = result[label]["worst_seeds"]
        worst.axhline(result[label]["worst"], color=colour, lw=1.4, label=f"fresh searches, {label} gains (median)")
        worst.plot([len(found) + 1] * len(seeds), seeds, "o", color=colour, ms=5)
        cost = np.sort(costs[label])
        ecdf.step(cost, np.arange(1, cost.size + 1) / cost.size, where="post", color=colour, label=label)
        ecdf.axvline(result[label]["mc_median"], color=colour, ls=":", lw=1.0)
    worst.set_xlabel("round (the fresh searches at the right) [-]")
    worst.set_ylabel(f"worst case: {result['objective']} [m]")
    worst.set_ylim(bottom=0.0)
    ecdf.set_xscale("log")
    ecdf.set_xlabel("validation sample's cost (tune.objective, flown law) [-]")
    ecdf.set_ylabel("fraction of samples [-]")
    worst.xaxis.set_major_locator(MaxNLocator(integer=True))
    worst.legend(fontsize="small", loc="lower left")
    ecdf.legend(fontsize="small", loc="lower right")
    for ax in (worst, ecdf):
        ax.grid(alpha=0.3, which="both")
    _title(fig, "Minimax tuning: worst case found and validation costs (dotted: medians)", title)
    return fig


def write(plan: tune_config.Plan, state: minimax.State, found: dict, columns: dict, out_dir) -> tuple:
    """Write ``summary.json`` and ``minimax.png`` to ``out_dir``; ``(summary, figure path)``."""
    out_dir = Path(out_dir)
    validated = {label: _validated(columns[label], plan.problem.objective) for label in ("default", "tuned")}
    result = summary(plan, state, found, validated)
    io.write_json(out_dir / "summary.json", result)
    costs = {label: validated[label]["costs"] for label in validated}
    figure = plotting.save_figure(minimax_figure(result, costs, plan.scenario.name), out_dir / "minimax.png")
    return result, figure
