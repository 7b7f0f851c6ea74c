"""A gain-tuning study of a scenario file: what ``jaxquad tune`` runs.

The scenario's ``[tune]`` sections (``schema.SECTIONS``) say which gains are tuned
(``[tune.bounds]``: one ``[low, high]`` per tuned gain; those of the scenario's ``controller.kind``
are tuned), the optimiser settings, the objective and
the samples. Training and validation samples are drawn from the scenario's ``[montecarlo]``
distributions with two different seeds, so validation sample i is sample i of a Monte Carlo study
with the validation seed. Training flies the smooth law ``tune.switching`` (φ annealed from
``tune.phi_start`` when given) over ``tune.train.duration`` with step ``tune.train.dt``; validation
flies the scenario's own law and step over ``tune.validation.duration``. Training counts a sample
as diverged past ``tune.train.divergence_margin`` times the ``[divergence]`` bounds (a margin for
the validation runs).

Files in ``out_dir``:

* ``checkpoint.npz`` and ``history.json`` (``tune.tune``; rerunning with ``resume`` continues);
* ``gains.toml``: the tuned gains (the best validated iterate) as ``[controller.position]`` and
  ``[controller.attitude]`` tables, a scenario file of its own (``jaxquad simulate --config``) or an
  overlay of one (``jaxquad simulate --config FILE --gains gains.toml``);
* ``validation/default_flown``, ``tuned_flown``, ``tuned_smooth``: Monte Carlo studies of the
  validation samples with the default and the tuned gains under the flown switching law, and with
  the tuned gains under the training law (not for a law without switching);
* ``report.json``: those studies' mean metrics and the tuned-to-default ratios;
* ``loss.png``, ``gains.png``, ``envelopes.png`` (validation error envelopes before and after) and
  ``trajectory.png`` (the scenario's own run before and after).
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad.app import io, plotting, study_dir
from jaxquad.config import dispersion, laws
from jaxquad.config import scenario as scenario_lib
from jaxquad.controllers import gains as gain_paths
from jaxquad.sim.metrics import Metrics
from jaxquad.studies import sampling
from jaxquad.studies import tuning as tune

__all__ = [
    "REPORTED",
    "Problem",
    "bounds_of",
    "check",
    "draw_batch",
    "gains_tables",
    "problem",
    "run",
    "settings_of",
    "training_document",
    "validation_document",
]

# Validation metrics whose tuned/default ratio is reported (means over the non-diverged samples).
REPORTED = ("pos_rms_window", "pos_rms", "att_rms_window_deg", "thrust_rms", "torque_rms", "diverged")


def settings_of(doc: dict) -> tune.Settings:
    """The Settings (with its Objective) of a validated scenario's ``[tune]`` sections."""
    section, weights = scenario_lib.values(doc, "tune"), scenario_lib.values(doc, "tune.objective")
    objective = tune.Objective(**{name: weights[name] for name in tune.Objective.__dataclass_fields__})
    return tune.Settings(
        iterations=section["iterations"],
        learning_rate=section["learning_rate"],
        final_fraction=section["final_fraction"],
        clip_norm=section["clip_norm"],
        gradient=section["gradient"],
        validate_every=section["validate_every"],
        checkpoint_every=section["checkpoint_every"],
        phi_start=section["phi_start"],
        safeguard=section["safeguard"],
        objective=objective,
    )


def bounds_of(doc: dict, gains) -> tuple:
    """One tune.Bound per key of ``[tune.bounds]`` that is a gain of the scenario's law (a study may
    bound the gains of several laws, so that one file tunes each with the same budget and
    objective); TuneError when none is."""
    kind = _kind(doc)
    given = {name: value for name, value in doc.get("tune", {}).get("bounds", {}).items() if name in laws.tunable(kind)}
    if not given:
        raise tune.TuneError(
            f"tune.bounds = {doc.get('tune', {}).get('bounds', {})!r}: expected at least one tuned "
            f"gain of controller.kind = {kind!r}; accepted: {', '.join(laws.tunable(kind))}"
        )
    return tuple(tune.Bound(tune.resolve(gains, name), float(low), float(high)) for name, (low, high) in given.items())


def _kind(doc: dict) -> str:
    return scenario_lib.values(doc, "controller")["kind"]


def _law(doc: dict) -> laws.Law:
    return laws.LAWS[_kind(doc)]


def _with(doc: dict, changes: dict) -> dict:
    """A deep copy of ``doc`` with ``{"section.key": value}`` set."""
    doc = copy.deepcopy(doc)
    for dotted, value in changes.items():
        section, _, key = dotted.rpartition(".")
        node = doc
        for part in section.split("."):
            node = node.setdefault(part, {})
        node[key] = value
    return doc


def _horizon_changes(doc: dict, duration: float, dt: float | None = None) -> dict:
    """Integration and metrics settings of a run over ``duration`` (the metrics window and the
    settling time are shortened to fit it)."""
    metrics = scenario_lib.values(doc, "metrics")
    changes = {
        "integration.duration": duration,
        "metrics.window": min(metrics["window"], duration),
        "metrics.settle_time": min(metrics["settle_time"], duration),
        "output.trajectory": False,
    }
    if dt is not None:
        changes["integration.dt"] = dt
    return changes


def training_document(doc: dict) -> dict:
    """The scenario of the training runs (module docstring), validated."""
    train = scenario_lib.values(doc, "tune.train")
    changes = _horizon_changes(doc, train["duration"], train["dt"])
    if _law(doc).switching is not None:
        changes[_law(doc).switching] = scenario_lib.values(doc, "tune")["switching"]
    bounds = scenario_lib.values(doc, "divergence")
    changes.update({f"divergence.{name}": train["divergence_margin"] * value for name, value in bounds.items()})
    out = _with(doc, changes)
    _validate(out, "tune.train")
    return out


def validation_document(doc: dict, switching: str | None = None) -> dict:
    """The scenario of the validation runs (its own law, or ``switching``), validated."""
    validation = scenario_lib.values(doc, "tune.validation")
    duration = validation["duration"] or scenario_lib.values(doc, "integration")["duration"]
    changes = _horizon_changes(doc, duration)
    changes.update({"montecarlo.samples": validation["samples"], "montecarlo.seed": validation["seed"]})
    if switching is not None and _law(doc).switching is not None:
        changes[_law(doc).switching] = switching
    out = _with(doc, changes)
    _validate(out, "tune.validation")
    return out


def _validate(doc: dict, section: str) -> None:
    """Validate a derived scenario; its errors name the ``[tune]`` key that caused them."""
    try:
        scenario_lib.validate(doc)
    except scenario_lib.ScenarioError as err:
        raise scenario_lib.ScenarioError(f"[{section}] gives a run that is not accepted: {err}") from None


def draw_batch(doc: dict, setup: scenario_lib.Setup, seed: int, n_samples: int) -> tune.Batch:
    """Samples 0 … n − 1 of the scenario's distributions under ``seed``, for ``setup``'s horizon."""
    nominal = sampling.Sample(setup.gains, setup.plant, setup.x0)
    batch, _ = sampling.draw_jit(
        jax.random.key(seed),
        dispersion.dispersions(doc, setup.gains),
        nominal,
        np.arange(n_samples),
        setup.config.duration,
    )
    return tune.Batch(batch.plant, batch.x0)


def gains_tables(gains, doc: dict) -> dict:
    """``{section: {key: value}}`` of a gains pytree of the scenario's law, in the scenario file's keys
    (``laws.tables``; ``power`` becomes ``c1``/``c2`` with the scenario's ``c2``)."""
    return laws.tables(_kind(doc), gains, scenario_lib.values(doc, "controller.attitude")["c2"])


def _overlay(doc: dict, tables: dict) -> dict:
    return _with(doc, {f"{section}.{key}": value for section, keys in tables.items() for key, value in keys.items()})


def check(doc: dict) -> None:
    """Raise ScenarioError or TuneError, naming the key, at the first ``[tune]`` setting that is not
    accepted: the schema, the relations between keys, the derived runs and the bounds (nothing is
    compiled)."""
    scenario_lib.validate(doc)
    train, validation = scenario_lib.values(doc, "tune.train"), scenario_lib.values(doc, "tune.validation")
    if train["seed"] == validation["seed"]:
        raise tune.TuneError(
            f"tune.validation.seed = {validation['seed']!r}: expected a seed other than "
            f"tune.train.seed = {train['seed']!r} (validation samples must be held out)"
        )
    settings = settings_of(doc)
    tune.check_settings(settings)
    if _law(doc).width is None and settings.phi_start is not None:
        raise tune.TuneError(
            f"tune.phi_start = {settings.phi_start!r}: controller.kind = {_kind(doc)!r} has no "
            "switching width to anneal; expected none"
        )
    training_document(doc)
    validation_document(doc)
    gains = scenario_lib.build(doc, jax.dtypes.canonicalize_dtype(jnp.float64)).gains
    tune.check_bounds(gains, bounds_of(doc, gains))


def _scenario_trajectory(doc: dict, dtype) -> dict:
    """The trajectory of the scenario's own run, as NumPy arrays."""
    return scenario_lib.own_run(_with(doc, {"output.trajectory": True}), dtype)[0]


class Problem(NamedTuple):
    """A tuning problem: the training and validation (flown) setups, the tuned gains' bounds, the
    settings and the two batches of samples."""

    train_setup: scenario_lib.Setup
    flown_setup: scenario_lib.Setup
    bounds: tuple
    settings: tune.Settings
    train: tune.Batch
    validation: tune.Batch


def problem(doc: dict, dtype=jnp.float32) -> Problem:
    """The Problem of a scenario's ``[tune]`` sections (``check`` first: errors before compiling)."""
    check(doc)
    train_setup = scenario_lib.build(training_document(doc), dtype)
    flown_setup = scenario_lib.build(validation_document(doc), dtype)
    train_values, validation_values = (
        scenario_lib.values(doc, "tune.train"),
        scenario_lib.values(doc, "tune.validation"),
    )
    return Problem(
        train_setup,
        flown_setup,
        bounds_of(doc, train_setup.gains),
        settings_of(doc),
        draw_batch(doc, train_setup, train_values["seed"], train_values["samples"]),
        draw_batch(doc, flown_setup, validation_values["seed"], validation_values["samples"]),
    )


def run(
    doc: dict, out_dir, dtype=jnp.float32, resume: bool = False, progress: Callable | None = None, evaluate: bool = True
) -> dict:
    """Tune the gains of a scenario (module docstring) and return the report (``report.json``).

    Raises ScenarioError or TuneError, naming the key, before anything is compiled.
    """
    doc = copy.deepcopy(doc)
    task = problem(doc, dtype)
    settings, bounds, train_setup, flown_setup = task.settings, task.bounds, task.train_setup, task.flown_setup
    out_dir = Path(out_dir)
    result = tune.tune(
        train_setup.controller,
        train_setup.config,
        train_setup.gains,
        bounds,
        settings,
        train_setup.reference,
        task.train,
        validation=task.validation,
        validation_config=flown_setup.config,
        validation_controller=flown_setup.controller,
        out_dir=out_dir,
        resume=resume,
        progress=progress,
        width=_width_path(doc, train_setup.gains),
    )
    best = result["best"]
    tables = gains_tables(best["gains"], doc)
    header = (
        f"Gains tuned by `jaxquad tune` (iteration {best['iteration']} of {settings.iterations}, the best "
        f"validated).\nTuned: {', '.join('.'.join(b.path) for b in bounds)}.\nUse: jaxquad simulate --config "
        "SCENARIO --gains gains.toml"
    )
    io.write_toml(out_dir / "gains.toml", tables, header)
    report = {
        "best_iteration": best["iteration"],
        "iterations": settings.iterations,
        "tuned": [".".join(b.path) for b in bounds],
        "gains": tables,
        "seconds": result["history"][-1]["seconds"] if result["history"] else 0.0,
    }
    if evaluate:
        report.update(_evaluate(doc, tables, dtype, out_dir, result["history"]))
    io.write_json(out_dir / "report.json", report)
    return report


def _width_path(doc: dict, gains):
    """The field path of the law's switching width (None for a law without switching)."""
    width = _law(doc).width
    return None if width is None else gain_paths.parse(gains, width)


def _evaluate(doc: dict, tables: dict, dtype, out_dir: Path, history: list) -> dict:
    """Monte Carlo studies of the validation samples (module docstring) and the figures."""
    key = _law(doc).switching  # None: a law without switching flies the same law in training
    smooth = scenario_lib.values(doc, "tune")["switching"] if key else None
    flown = scenario_lib.values(doc, key.rpartition(".")[0])["switching"] if key else None
    runs = [("default", {}, "flown", None), ("tuned", tables, "flown", None)]
    studies, rows = {}, {}
    for label, gains_doc, law, switching in runs + ([("tuned", tables, "smooth", smooth)] if key else []):
        name = f"{label}_{law}"
        study_doc = _overlay(validation_document(doc, switching), gains_doc)
        studies[name] = study_dir.run(study_doc, out_dir / "validation" / name, dtype, figures=False)
        rows[name] = _row(studies[name].columns)
    ratios = {
        metric: rows["tuned_flown"][metric] / rows["default_flown"][metric]
        for metric in REPORTED
        if metric != "diverged" and rows["default_flown"][metric]
    }
    trajectories = {
        "default": _scenario_trajectory(doc, dtype),
        "tuned": _scenario_trajectory(_overlay(doc, tables), dtype),
    }
    figures = plotting.save_tuning_figures(
        history,
        {label: (studies[f"{label}_flown"].columns, studies[f"{label}_flown"].t) for label in ("default", "tuned")},
        trajectories,
        out_dir,
    )
    return {
        "laws": {"flown": flown, "smooth": smooth},
        "validation": rows,
        "ratios_flown": ratios,
        "figures": [p.name for p in figures],
    }


def _row(columns: dict) -> dict:
    """``tune.mean_metrics`` of a study's columns, and the number of samples."""
    metrics = Metrics(**{name: columns.get(name) for name in Metrics._fields})  # estimates_final: dotted columns
    return {**tune.mean_metrics(metrics), "samples": int(np.size(columns["diverged"]))}
