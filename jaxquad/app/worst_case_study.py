"""A worst-case search of a scenario's time-varying uncertainty: what ``jaxquad worst-case`` runs, and
its files.

``config.worst_case_plan.plan`` turns the Scenario's ``[worst_case]`` sections into a typed Plan (the
Box of knots, the flown and smooth set-ups, the Settings and the Budget); ``studies.worst_case.run``
searches; this module keeps the files in ``out_dir``:

* ``checkpoint.pkl``: the search's State (``studies.worst_case.State``: NumPy values and bytes) after
  every iteration, with the run's identity (``Plan.identity``): ``resumed``
  continues from it, exactly, or refuses it, naming the file, when it is of another set-up or cannot
  be read;
* ``worst.toml``: the scenario with the knots found in its ``[truth]`` and ``[disturbance]`` sections,
  over the search's horizon at the scenario's own step (``worst_case_plan.worst_scenario``), which
  ``jaxquad simulate --config worst.toml --x64`` flies; ``trajectory.npz``: that run in float64, whose
  cost J64 confirms the search's J (``confirmed_ratio`` = J64 / J);
* ``summary.json``: the worst case (its cost in the search's law and dtype and in float64 at the own
  step, its knots, the box), the search's curve and counts, and its rank among Monte Carlo samples of
  the same box under the search's law and dtype: ``worst_case.samples`` knots uniform in the box
  (``mc_uniform``) and as many draws of the signal families (``mc_families``), for each how many of
  the N it is above (a diverged candidate is above every one that did not diverge) and their max,
  median and 99.9th percentile over those that did not diverge;
* ``signals.png``, ``response.png`` and ``search.png`` (``app.worst_case_figures``).
"""

from __future__ import annotations

import dataclasses
import math
import pickle
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad.app import compile_cache, exported, io, worst_case_figures
from jaxquad.app.run_dir import PROGRESS
from jaxquad.app.settings_diff import differences
from jaxquad.config import derived, identity, worst_case_plan
from jaxquad.config import scenario as scenario_lib
from jaxquad.config.keys import ScenarioError
from jaxquad.config.typed import Scenario
from jaxquad.plant import signals
from jaxquad.studies import compare
from jaxquad.studies import worst_case as wc

__all__ = ["CHECKPOINT", "RANKED", "UNITS", "Checkpoints", "WorstCaseError", "resumed", "run"]

# Settings that no program depends on: a second run that changes only these loads the same programs.
UNTRACED = ("worst_case.budget", "worst_case.iterations", "worst_case.samples", "worst_case.method")

CHECKPOINT = PROGRESS["worst-case"][0]  # the checkpoint file in the output directory
RANKED = ("mc_uniform", "mc_families")  # the Monte Carlo streams the worst case is ranked against
UNITS = {"mass": "-", "inertia": "-", "force": "N", "torque": "N m"}  # of the knot values and bounds
_AGAIN = "pass --overwrite to start again"

Progress = Callable[[str, wc.State, wc.Budget], None]


class WorstCaseError(ScenarioError):
    """A checkpoint that cannot be resumed; the message is one line naming the file."""


@dataclass(frozen=True)
class Checkpoints:
    """A run's state at ``path`` (one atomic pickle): ``{"setup", "state"}``, the setup being the
    run's identity (``Plan.identity``), which a resumed run must share, and the state one of ``kind``
    (the search's ``studies.worst_case.State``; minimax tuning's rounds keep theirs the same way)."""

    path: Path
    setup: dict
    kind: type = wc.State

    def save(self, state) -> None:
        record = {"setup": self.setup, "state": state}
        with io.atomic_path(self.path) as tmp:
            tmp.write_bytes(pickle.dumps(record))

    def load(self):
        """The State saved, None where there is none; WorstCaseError where it cannot be read or is of
        another set-up (naming the keys that differ)."""
        if not self.path.exists():
            return None
        try:
            record = pickle.loads(self.path.read_bytes())
            setup, state = record["setup"], record["state"]
        except Exception:  # a truncated, corrupt or foreign file: whatever unpickling it raises
            raise WorstCaseError(f"{self.path}: the checkpoint cannot be read; {_AGAIN}") from None
        if setup != self.setup or not isinstance(state, self.kind):
            raise WorstCaseError(
                f"{self.path}: a checkpoint of another set-up ({differences(setup, self.setup)}); "
                f"resume refused, {_AGAIN}"
            )
        return state


def resumed(plan: worst_case_plan.Plan, out_dir) -> wc.State | None:
    """The State of the checkpoint in ``out_dir`` (None: none); WorstCaseError, naming the file, where
    it cannot be read or is of another set-up than ``plan``'s. Nothing is compiled."""
    return Checkpoints(Path(out_dir) / CHECKPOINT, plan.identity).load()


def run(plan: worst_case_plan.Plan, out_dir, state: wc.State | None = None, progress: Progress | None = None) -> dict:
    """Search the worst case of a Plan in its dtype from ``state`` (None: the start; ``resumed``),
    checkpointing after every iteration, confirm it in float64, rank it against Monte Carlo and write
    the files (module docstring); returns the summary (``summary.json``) and the figures' names.
    Leaves JAX in float64 (the confirmation's)."""
    out_dir = Path(out_dir)
    checkpoints = Checkpoints(out_dir / CHECKPOINT, plan.identity)
    dtype = jnp.dtype(plan.dtype)
    told = (lambda name, s: progress(name, s, plan.budget)) if progress is not None else None
    compiler = _compiler(plan)
    found = wc.run(wc.make(plan.problem, plan.settings, dtype, compiler), plan.budget, state, told, checkpoints.save)
    rank = {kind: _rank(found, _monte_carlo(plan, kind, progress, compiler)) for kind in RANKED}
    jax.config.update("jax_enable_x64", True)
    worst = worst_case_plan.worst_scenario(plan.scenario, found)
    io.write_toml(out_dir / "worst.toml", _tables(worst.document()), _header(plan, found))
    trajectory, metrics = _flown(worst)
    io.write_npz(out_dir / "trajectory.npz", trajectory)
    over = derived.horizon_changes(plan.scenario, found.box.horizon)
    nominal, _ = _flown(derived.derived(plan.scenario, over, "worst_case"))
    confirmed = float(metrics[plan.problem.objective])
    summary = _summary(plan, found, confirmed, bool(metrics["diverged"]), rank)
    io.write_json(out_dir / "summary.json", summary)
    times = np.linspace(0.0, found.box.horizon, 20 * found.box.knots + 1)
    figures = worst_case_figures.save(
        found.box,
        times,
        _paths(found, times),
        {"worst case": trajectory, "the scenario's own signals": nominal},
        summary,
        out_dir,
    )
    return {**summary, "figures": [p.name for p in figures]}


def _compiler(plan: worst_case_plan.Plan) -> Callable:
    """The search's ``compiler``: its traced programs kept beside the compilation cache
    (``app.exported``, in ``exported/`` of ``compile_cache.directory()``), so that a second run of
    the same set-up neither traces nor compiles (also with another budget, Monte Carlo sample count or
    method: ``UNTRACED``); plain ``jax.jit`` with the cache off."""
    folder = compile_cache.directory()
    traced = {key: value for key, value in plan.identity.items() if key not in UNTRACED}
    return exported.programs(None if folder is None else folder / "exported", identity.fingerprint(traced))


def _monte_carlo(plan: worst_case_plan.Plan, kind: str, progress: Progress | None, compiler: Callable) -> np.ndarray:
    """(samples,) the ranking values (``Score.key``) of ``worst_case.samples`` draws of ``kind``."""
    samples, settings = plan.scenario.worst_case.samples, dataclasses.replace(plan.settings, method=kind)
    budget = wc.Budget(None, math.ceil(samples / settings.batch))
    told = (lambda name, s: progress(name, s, budget)) if progress is not None else None
    search = wc.make(plan.problem, settings, jnp.dtype(plan.dtype), compiler)
    return wc.run(search, budget, progress=told).costs()[:samples]


def _rank(found: wc.Found, costs: np.ndarray) -> dict:
    """How ``found`` ranks among the Monte Carlo ranking values ``costs`` (module docstring)."""
    key = found.state.key
    finite = costs[np.isfinite(costs)]
    stats = {
        name: float(of(finite)) if finite.size else math.nan
        for name, of in (("max", np.max), ("median", np.median), ("p999", lambda c: np.percentile(c, 99.9)))
    }
    return {
        "samples": int(costs.size),
        "above": int(np.sum(costs < key)),
        "diverged": int(costs.size - finite.size),
        **stats,
    }


def _flown(scenario: Scenario) -> tuple:
    """``(trajectory, metrics)`` of the logged float64 run of ``scenario`` (``compare.own_run``)."""
    setup = scenario_lib.build(scenario.with_({"output.trajectory": True}), jnp.float64)
    return compare.own_run(setup, setup.config.log_every)


def _paths(found: wc.Found, times: np.ndarray) -> np.ndarray:
    """(C, T) each searched channel's knot signal at ``times`` [s], in its unit (``Box``)."""
    path = lambda v, t: signals.value(signals.knots(v, 0.0, found.box.horizon, jnp.float64), t)
    return np.asarray(jax.vmap(jax.vmap(path, (None, 0)), (0, None))(jnp.asarray(found.knots()), jnp.asarray(times)))


def _tables(document: dict, prefix: str = "") -> dict:
    """``{"section.sub": {key: value}}`` of a nested document, as ``io.write_toml`` writes it; the
    top-level keys under ``""``, first."""
    leaves = {key: value for key, value in document.items() if not isinstance(value, dict)}
    tables = {prefix: leaves} if leaves else {}
    for key, value in document.items():
        if isinstance(value, dict):
            tables.update(_tables(value, f"{prefix}.{key}" if prefix else key))
    return tables


def _header(plan: worst_case_plan.Plan, found: wc.Found) -> str:
    """The comment at the top of ``worst.toml``: what found it, its cost, how to fly it."""
    return (
        f"The worst case that `jaxquad worst-case` found ({found.method}, {found.state.iteration} iterations, "
        f"{plan.dtype} at dt = {plan.search.integration.dt:g} s): {plan.problem.objective} = {found.cost:.6g}.\n"
        "Use: jaxquad simulate --config worst.toml --x64"
    )


def _summary(plan: worst_case_plan.Plan, found: wc.Found, confirmed: float, diverged: bool, rank: dict) -> dict:
    box, state = found.box, found.state
    labels = box.labels()
    knots = found.knots()
    unit = lambda label: UNITS[label.partition(".")[0]]
    return {
        "scenario": plan.scenario.name,
        "objective": plan.problem.objective,
        "method": found.method,
        "dtype": plan.dtype,
        "worst_cost": found.cost,
        "diverged": found.diverged,
        "worst_cost_float64": confirmed,
        "diverged_float64": diverged,
        "confirmed_ratio": confirmed / found.cost if found.cost else math.nan,
        "dims": box.dims,
        "channels": labels,
        "bounds": {label: {"bound": b, "unit": unit(label)} for label, b in zip(labels, box.bound)},
        "horizon": box.horizon,
        "dt": {"search": plan.search.integration.dt, "float64": plan.scenario.integration.dt},
        "knot_times": wc.knot_times(box),
        "knots": dict(zip(labels, knots)),
        "iterations": state.iteration,
        "evaluations": state.evaluations,
        "seconds": state.seconds,
        "curve": [list(point) for point in state.curve],
        "rank": rank,
    }
