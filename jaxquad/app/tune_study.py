"""A gain-tuning study of a scenario file: what ``jaxquad tune`` runs, and its files.

``jaxquad.config.tune_plan.plan`` turns the Scenario's ``[tune]`` sections into a typed Plan (the
derived scenarios, their set-ups, the Problem and the optimiser's Settings, each made once);
``jaxquad.studies.tuning.tune`` tunes; this module keeps the files in ``out_dir``:

* ``checkpoint.npz`` (NpzCheckpoints, with a checksum and the set-up's fingerprint: rerunning
  with ``resume`` continues, or is refused, naming the file, when the checkpoint is not usable) and
  ``history.json``;
* ``gains.toml``: the tuned gains (the best validated iterate) as ``[controller.position]`` and
  ``[controller.attitude]`` tables, a scenario file of its own (``jaxquad simulate --config``) or an
  overlay of one (``jaxquad simulate --config FILE --gains gains.toml``);
* ``validation/default_flown``, ``tuned_flown``, ``tuned_smooth``: Monte Carlo studies of the
  validation samples with the default and the tuned gains under the flown switching law, and with
  the tuned gains under the training law (not for a law without switching);
* ``report.json``: the run's warnings (``tune_warnings``: settings without effect, then the run's),
  those studies' mean metrics and the tuned-to-default ratios;
* with ``tune.adversary.rounds`` > 0 (minimax tuning): ``rounds.pkl``, ``summary.json`` and
  ``minimax.png`` (``app.minimax_study``);
* ``loss.png``, ``gains.png``, ``envelopes.png`` (validation error envelopes before and after) and
  ``trajectory.png`` (the scenario's own run before and after).
"""

from __future__ import annotations

import json
import sys
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad.app import io, minimax_study, plotting, study_dir, tune_warnings
from jaxquad.app.run_dir import PROGRESS
from jaxquad.app.settings_diff import differences
from jaxquad.config import identity
from jaxquad.config import scenario as scenario_lib
from jaxquad.config import study_plan as study_config
from jaxquad.config import tune_plan as tune_config
from jaxquad.config.typed import Scenario
from jaxquad.studies import compare, statistics
from jaxquad.studies import tuning as tune

__all__ = ["CHECKPOINT", "REPORTED", "NpzCheckpoints", "check", "run"]

CHECKPOINT = PROGRESS["tune"][0]  # the checkpoint file in the output directory
# Validation metrics whose tuned/default ratio is reported (means over the non-diverged samples).
REPORTED = (
    "pos_rms",
    "pos_rms_window",
    "att_rms_deg",
    "att_rms_window_deg",
    "rate_peak",
    "thrust_rms",
    "torque_rms",
    "diverged",
)


_AGAIN = "pass --overwrite to start again"
_STAMPS = ("fingerprint", "checksum")  # what a checkpoint file holds beside its contents
_CONTENTS = ("iteration", "history", "setup")  # and beside the leaves of the state


@dataclass(frozen=True)
class NpzCheckpoints:
    """A tune.CheckpointStore of one atomic ``.npz`` file at ``path``: the iteration, every leaf of the
    loop state (``leaf_0000`` …, in ``jax.tree.leaves`` order), the history as JSON, the ``setup`` it
    belongs to (JSON: the whole tuning set-up, ``tuning.Plan.identity``; none by default), its ``fingerprint`` and
    a ``checksum`` of all of them (``study_dir.checksum``), as a Monte Carlo chunk has.

    ``load`` refuses (TuneError naming the file, what is wrong and what to do) a file that cannot be
    read, that is not a checkpoint, whose contents do not match its checksum, that is of another
    set-up (naming the keys that differ) or whose iteration, history and state do not fit together.
    Unlike a chunk, which is one of many and is recomputed, a checkpoint is the whole run so far: it
    is not replaced without the user's word (``--overwrite``)."""

    path: Path
    setup: dict = field(default_factory=dict)

    def save(self, checkpoint: tune.Checkpoint) -> None:
        leaves = jax.tree.leaves(checkpoint.state)
        arrays = {f"leaf_{i:04d}": np.asarray(leaf) for i, leaf in enumerate(leaves)}
        arrays["iteration"] = np.asarray(checkpoint.iteration)
        arrays["history"] = np.asarray(json.dumps(io.to_jsonable(checkpoint.history)))
        arrays["setup"] = np.asarray(json.dumps(self.setup, sort_keys=True))
        arrays["fingerprint"] = np.asarray(identity.fingerprint(self.setup))
        arrays["checksum"] = np.asarray(study_dir.checksum(arrays))
        io.write_npz(self.path, arrays)

    def check(self) -> None:
        """TuneError where ``load`` would refuse the file there (as far as it can tell without the
        loop's state: all but the number of state arrays); nothing when there is none."""
        if Path(self.path).exists():
            self._verified()

    def _refused(self, problem: str) -> tune.TuneError:
        return tune.TuneError(f"{self.path}: {problem}")

    def _verified(self) -> dict:
        """The arrays of the file but its checksum, verified: they match it, their fingerprint is
        the set-up's, and their iteration is an integer no smaller than the history's length."""
        try:
            with np.load(self.path, allow_pickle=False) as data:
                arrays = {name: data[name] for name in data.files}
        except (OSError, ValueError, EOFError, zipfile.BadZipFile):
            raise self._refused(f"the checkpoint cannot be read (truncated or corrupt); {_AGAIN}") from None
        if any(key not in arrays for key in (*_STAMPS, *_CONTENTS)):
            raise self._refused(f"not a tuning checkpoint (it holds no checksum or no set-up); {_AGAIN}")
        if str(arrays.pop("checksum")) != study_dir.checksum(arrays):
            raise self._refused(f"the checkpoint is corrupt (its contents do not match its checksum); {_AGAIN}")
        if str(arrays["fingerprint"]) != identity.fingerprint(self.setup):
            changed = differences(json.loads(str(arrays["setup"])), self.setup)
            raise self._refused(f"a checkpoint of another tuning set-up ({changed}); resume refused, {_AGAIN}")
        iteration, history = arrays["iteration"], json.loads(str(arrays["history"]))
        if iteration.shape != () or iteration.dtype.kind != "i" or not 0 <= len(history) <= int(iteration):
            raise self._refused(
                f"the checkpoint does not fit together (iteration {iteration.tolist()!r} after "
                f"{len(history)} history records); {_AGAIN}"
            )
        return arrays

    def load(self, like: tune.LoopState) -> tune.Checkpoint | None:
        if not Path(self.path).exists():
            return None
        arrays = self._verified()
        leaves, structure = jax.tree.flatten(like)
        saved = sum(name.startswith("leaf_") for name in arrays)
        if saved != len(leaves):
            raise self._refused(f"the checkpoint holds {saved} state arrays, not {len(leaves)}; {_AGAIN}")
        iteration, history = int(arrays["iteration"]), json.loads(str(arrays["history"]))
        restored = [jnp.asarray(arrays[f"leaf_{i:04d}"], jnp.asarray(leaf).dtype) for i, leaf in enumerate(leaves)]
        return tune.Checkpoint(iteration, jax.tree.unflatten(structure, restored), history)


def check(scenario: Scenario, dtype=jnp.float32, evaluate: bool = True, resume_from=None) -> tune_config.Plan:
    """The tuning Plan of a scenario (``config.tune_plan.plan``); ScenarioError or TuneError, naming the
    key, at the first ``[tune]`` setting that is not accepted, TooLargeError (``app.memory``) when the
    validation studies' results (``evaluate``) would not fit in memory, and TuneError when the
    checkpoint in the output directory ``resume_from`` (a run to resume; None: none) is not usable
    (``NpzCheckpoints.check``); nothing is compiled or written."""
    sized_by = ("tune.validation.samples", "tune.validation.duration (default: integration.duration)")
    plan = tune_config.plan(scenario, dtype, (lambda study: study_dir.fits(study, sized_by)) if evaluate else None)
    if resume_from is not None and plan.search is None:
        NpzCheckpoints(Path(resume_from) / CHECKPOINT, plan.identity).check()
    elif resume_from is not None:
        minimax_study.checkpoints(plan, resume_from).load()
    return plan


def run(
    plan: tune_config.Plan,
    out_dir,
    resume: bool = False,
    progress: Callable | None = None,
    evaluate: bool = True,
    searching: Callable | None = None,
) -> dict:
    """Tune the gains of a scenario by its Plan (``check``; module docstring), in the Plan's dtype, and
    return the report (``report.json``); with ``tune.adversary.rounds`` > 0 by minimax tuning
    (``app.minimax_study``: its rounds' searches and the fresh ones call ``searching``), whose
    summary the report holds under ``minimax``.

    Raises TuneError naming the checkpoint file (``resume``) before anything is compiled. Prints on
    stderr, and reports, each setting given that has no effect (``tune_warnings.unread``).
    """
    scenario, problem, settings = plan.scenario, plan.problem, plan.settings
    out_dir = Path(out_dir)
    checkpoints = NpzCheckpoints(out_dir / CHECKPOINT, plan.identity)
    if resume:
        checkpoints.check()
    unread = tune_warnings.unread(scenario)
    for text in unread:
        print(f"  warning: {text}", file=sys.stderr, flush=True)
    diagnosis = _diagnose(problem, settings, out_dir) if scenario.tune.diagnose else None
    if plan.search is None:
        result = tune.tune(problem, settings, checkpoints=checkpoints, resume=resume, progress=progress)
        history, gains, best = result.history, result.best.gains, result.best.iteration
        chosen = f"iteration {best} of {settings.iterations}, the best validated"
    else:
        state, gains = minimax_study.rounds(plan, out_dir, resume, progress, searching)
        history, best = list(state.history), settings.iterations
        chosen = f"minimax tuning: the last of {state.rounds} rounds' final iterate"
    io.write_json(out_dir / "history.json", history)
    tables = tune_config.gains_tables(gains, scenario)
    tuned = [b.name for b in problem.bounds]
    header = (
        f"Gains tuned by `jaxquad tune` ({chosen}).\nTuned: {', '.join(tuned)}.\n"
        "Use: jaxquad simulate --config SCENARIO --gains gains.toml"
    )
    warned = [*unread, *tune_warnings.warnings(history)]
    io.write_toml(out_dir / "gains.toml", tables, "\n".join([header, *(f"Warning: {text}." for text in warned)]))
    report = {
        "warnings": warned,
        "best_iteration": best,
        "iterations": settings.iterations,
        "tuned": tuned,
        "gains": tables,
        "seconds": history[-1]["seconds"] if history else 0.0,
    }
    if diagnosis is not None:
        report["diagnostics"] = diagnosis
    if evaluate:
        evaluated, columns = _evaluate(plan, tables, out_dir, history)
        if plan.search is not None:
            found = {
                "default": minimax_study.fresh_searches(plan, problem.gains, "default gains", searching),
                "tuned": minimax_study.fresh_searches(plan, gains, "tuned gains", searching),
            }
            report["minimax"], figure = minimax_study.write(plan, state, found, columns, out_dir)
            evaluated["figures"] = [*evaluated["figures"], figure.name]
        report.update(evaluated)
    io.write_json(out_dir / "report.json", report)
    return report


def _diagnose(problem: tune.Problem, settings: tune.Settings, out_dir: Path) -> dict:
    """``tune.diagnose``: the landscape at the starting gains (``studies.tuning.diagnostics``), written
    to ``diagnostics.json`` and ``diagnostics.png`` and summarised on stderr; returns the summary."""
    found = tune.landscape(problem, settings.learning_rate * tune.SCAN)
    io.write_json(out_dir / "diagnostics.json", found.summary())
    plotting.save_figure(plotting.landscape_figure(found), out_dir / "diagnostics.png")
    summary = {
        "gradient_norm": found.gradient_norm,
        "median_cosine": float(np.median(found.cosines)),
        "half_cosine": found.half_cosine,
        "jump_ratio": found.jump_ratio,
    }
    print(
        f"  diagnostics: |grad| {found.gradient_norm:.3g}; per-sample gradients agree with it at a median "
        f"cosine {summary['median_cosine']:.3f} (halves {found.half_cosine:.3f}); the line scan's largest "
        f"step is {found.jump_ratio:.3g}x its median (a jump when far above ~3); wrote {out_dir}/diagnostics.png",
        file=sys.stderr,
    )
    return summary


def _scenario_trajectory(scenario: Scenario, dtype) -> dict:
    """The trajectory of the scenario's own run, as NumPy arrays."""
    setup = scenario_lib.build(scenario.with_({"output.trajectory": True}), dtype)
    return compare.own_run(setup, setup.config.log_every)[0]


def _evaluate(plan: tune_config.Plan, tables: dict, out_dir: Path, history: list) -> tuple:
    """Monte Carlo studies of the validation samples (module docstring) and the figures: ``(the
    report's entries, {"default": columns, "tuned": columns} of the flown law's studies)``."""
    scenario, dtype = plan.scenario, plan.dtype
    flown, smooth = tune_config.switching_laws(scenario)
    tuned = [("tuned_flown", tune_config.with_gains(plan.validation, tables))]
    if smooth:
        smooth_run = tune_config.validation_scenario(scenario, smooth)
        tuned.append(("tuned_smooth", tune_config.with_gains(smooth_run, tables)))
    runs = [("default_flown", plan.validation_study), *((name, study_config.plan(s, dtype)) for name, s in tuned)]
    studies, rows = {}, {}
    for name, study in runs:
        studies[name] = study_dir.run(study, out_dir / "validation" / name, figures=False)
        rows[name] = _row(studies[name].columns)
    ratios = {
        metric: rows["tuned_flown"][metric] / rows["default_flown"][metric]
        for metric in REPORTED
        if metric != "diverged" and rows["default_flown"][metric]
    }
    trajectories = {
        "default": _scenario_trajectory(scenario, dtype),
        "tuned": _scenario_trajectory(tune_config.with_gains(scenario, tables), dtype),
    }
    figures = plotting.save_tuning_figures(
        history,
        {label: (studies[f"{label}_flown"].columns, studies[f"{label}_flown"].t) for label in ("default", "tuned")},
        trajectories,
        out_dir,
        flights=(
            _flights(plan.training, scenario.tune.train.samples),
            _flights(plan.validation, scenario.tune.validation.samples),
        ),
    )
    entries = {
        "laws": {"flown": flown, "smooth": smooth},
        "validation": rows,
        "ratios_flown": ratios,
        "figures": [p.name for p in figures],
    }
    return entries, {label: studies[f"{label}_flown"].columns for label in ("default", "tuned")}


def _flights(scenario: Scenario, samples: int) -> str:
    """What the runs of ``scenario`` fly, for a figure: ``64 samples of 10 s at dt = 0.01 s``."""
    integration = scenario.integration
    return f"{samples} samples of {integration.duration:g} s at dt = {integration.dt:g} s"


def _row(columns: dict) -> dict:
    """``tune.mean_metrics`` of a study's columns, and the number of samples."""
    metrics = statistics.batched_metrics(columns)
    return {**tune.mean_metrics(metrics), "samples": int(np.size(columns["diverged"]))}
