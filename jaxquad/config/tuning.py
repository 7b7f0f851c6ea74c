"""A scenario file's ``[tune]`` sections as a typed tuning Problem and Settings.

The ``[tune]`` sections (``schema.SECTIONS``) say which gains are tuned (``[tune.bounds]``: one
``[low, high]`` per tuned gain; those of the scenario's ``controller.kind`` are tuned), the
optimiser settings, the objective and the samples. Training and validation samples are drawn from
the scenario's ``[montecarlo]`` distributions with two different seeds, so validation sample i is
sample i of a Monte Carlo study with the validation seed. Training flies the smooth law
``tune.switching`` (φ annealed from ``tune.phi_start`` when given) and the singularity guard
``tune.guard`` (smooth: no jump in the torque where it engages) over ``tune.train.duration``
with step ``tune.train.dt``; validation flies the scenario's own law and step over
``tune.validation.duration``. Training counts a sample as diverged past
``tune.train.divergence_margin`` times the ``[divergence]`` bounds (a margin for the validation runs).
"""

from __future__ import annotations

import copy
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad.config import dispersion, laws
from jaxquad.config import scenario as scenario_lib
from jaxquad.config.shown import shown
from jaxquad.controllers import gains as gain_paths
from jaxquad.controllers import qabc_gains
from jaxquad.sim.setup import Setup
from jaxquad.studies import sampling
from jaxquad.studies import tuning as tune

__all__ = [
    "bounds_of",
    "check",
    "draw_batch",
    "gains_tables",
    "objective_of",
    "problem",
    "settings_of",
    "switching_laws",
    "training_document",
    "validation_document",
    "with_changes",
    "with_gains",
]


def settings_of(doc: dict) -> tune.Settings:
    """The Settings of a validated scenario's ``[tune]`` section (its keys are Settings' field names)."""
    section = scenario_lib.values(doc, "tune")
    return tune.Settings(**{field.name: section[field.name] for field in dataclasses.fields(tune.Settings)})


def objective_of(doc: dict) -> tune.Objective:
    """The Objective of a validated scenario's ``[tune.objective]`` section (its keys are Objective's field names)."""
    weights = scenario_lib.values(doc, "tune.objective")
    return tune.Objective(**{field.name: weights[field.name] for field in dataclasses.fields(tune.Objective)})


def _kind(doc: dict) -> str:
    return scenario_lib.values(doc, "controller")["kind"]


def _law(doc: dict) -> laws.Law:
    return laws.LAWS[_kind(doc)]


def bounds_of(doc: dict, gains) -> tuple:
    """One tune.Bound per key of ``[tune.bounds]`` that is a gain of the scenario's law (a study may
    bound the gains of several laws, so that one file tunes each with the same budget and
    objective); TuneError when none is."""
    given = _given_bounds(doc)
    return tuple(
        tune.Bound(tune.resolve(gains, name), float(low), float(high), f"tune.bounds.{name}")
        for name, (low, high) in given.items()
    )


def _given_bounds(doc: dict) -> dict:
    """``{name as written: [low, high]}`` of the ``[tune.bounds]`` keys that are gains of the
    scenario's law; TuneError when none is."""
    kind = _kind(doc)
    given = {name: value for name, value in doc.get("tune", {}).get("bounds", {}).items() if name in laws.tunable(kind)}
    if not given:
        raise tune.TuneError(
            f"tune.bounds = {shown(doc.get('tune', {}).get('bounds', {}))}: expected at least one tuned "
            f"gain of controller.kind = {shown(kind)}; accepted: {', '.join(laws.tunable(kind))}"
        )
    return given


def with_changes(doc: dict, changes: dict) -> dict:
    """A deep copy of ``doc`` with ``{"section.key": value}`` set."""
    doc = copy.deepcopy(doc)
    for dotted, value in changes.items():
        section, _, key = dotted.rpartition(".")
        node = doc
        for part in section.split("."):
            node = node.setdefault(part, {})
        node[key] = value
    return doc


def with_gains(doc: dict, tables: dict) -> dict:
    """A deep copy of ``doc`` with the gains ``tables`` (``gains_tables``) laid over its own."""
    changes = {f"{section}.{key}": value for section, keys in tables.items() for key, value in keys.items()}
    return with_changes(doc, changes)


def _horizon_changes(doc: dict, duration: float, dt: float | None = None) -> dict:
    """Integration and metrics settings of an unlogged run over ``duration`` (the metrics window and
    the settling time are shortened to fit it)."""
    metrics = scenario_lib.values(doc, "metrics")
    changes = {
        "integration.duration": duration,
        "metrics.window": min(metrics["window"], duration),
        "metrics.settle_time": min(metrics["settle_time"], duration),
        "output.trajectory": False,
        "output.figures": False,
    }
    if dt is not None:
        changes["integration.dt"] = dt
    return changes


def _validated(doc: dict, section: str) -> dict:
    """``doc``, a derived scenario, validated; its errors name the ``[tune]`` section that caused them."""
    try:
        scenario_lib.validate(doc)
    except scenario_lib.ScenarioError as err:
        raise scenario_lib.ScenarioError(f"[{section}] gives a run that is not accepted: {err}") from None
    return doc


def training_document(doc: dict) -> dict:
    """The scenario of the training runs (module docstring), validated."""
    train = scenario_lib.values(doc, "tune.train")
    changes = _horizon_changes(doc, train["duration"], train["dt"])
    tune_values = scenario_lib.values(doc, "tune")
    if _law(doc).switching is not None:
        changes[_law(doc).switching] = tune_values["switching"]
    changes[_law(doc).guard] = tune_values["guard"]
    bounds = scenario_lib.values(doc, "divergence")
    changes.update({f"divergence.{name}": train["divergence_margin"] * value for name, value in bounds.items()})
    return _validated(with_changes(doc, changes), "tune.train")


def validation_document(doc: dict, switching: str | None = None) -> dict:
    """The scenario of the validation runs (its own law, or ``switching``), validated."""
    validation = scenario_lib.values(doc, "tune.validation")
    duration = validation["duration"] or scenario_lib.values(doc, "integration")["duration"]
    changes = _horizon_changes(doc, duration)
    changes.update({"montecarlo.samples": validation["samples"], "montecarlo.seed": validation["seed"]})
    if switching is not None and _law(doc).switching is not None:
        changes[_law(doc).switching] = switching
    return _validated(with_changes(doc, changes), "tune.validation")


def switching_laws(doc: dict) -> tuple:
    """``(flown, smooth)``: the switching law the scenario flies and the one it is tuned with (both
    None for a law without switching, which flies the same law in training)."""
    key = _law(doc).switching
    if key is None:
        return None, None
    return scenario_lib.values(doc, key.rpartition(".")[0])["switching"], scenario_lib.values(doc, "tune")["switching"]


def draw_batch(doc: dict, setup: Setup, seed: int, n_samples: int) -> tune.Batch:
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
    return laws.tables(_kind(doc), gains, lambda section: scenario_lib.values(doc, section))


def check(doc: dict) -> None:
    """Raise ScenarioError or TuneError, naming the key, at the first ``[tune]`` setting that is not
    accepted: the schema, the relations between keys, the derived runs and the bounds (nothing is
    compiled)."""
    scenario_lib.validate(doc)
    train, validation = scenario_lib.values(doc, "tune.train"), scenario_lib.values(doc, "tune.validation")
    if train["seed"] == validation["seed"]:
        raise tune.TuneError(
            f"tune.validation.seed = {shown(validation['seed'])}: expected a seed other than "
            f"tune.train.seed = {shown(train['seed'])} (validation samples must be held out)"
        )
    settings = settings_of(doc)
    tune.check_settings(settings)
    tune.check_objective(objective_of(doc))
    if _law(doc).width is None and settings.phi_start is not None:
        raise tune.TuneError(
            f"tune.phi_start = {shown(settings.phi_start)}: controller.kind = {shown(_kind(doc))} has no "
            "switching width to anneal; expected none"
        )
    given = _given_bounds(doc)
    mass = qabc_gains.POSITION.gamma_m.key
    if mass in given and scenario_lib.values(doc, "controller.position")[mass] == 0.0:
        raise tune.TuneError(
            f"tune.bounds.{mass} = {shown(given[mass])}: controller.position.{mass} = 0 builds the loop without "
            f"mass adaptation; expected a starting controller.position.{mass} > 0 to tune it from"
        )
    training_document(doc)
    validation_document(doc)
    gains = scenario_lib.build(doc, jax.dtypes.canonicalize_dtype(jnp.float64)).gains
    tune.check_bounds(gains, bounds_of(doc, gains))


def problem(doc: dict, dtype=jnp.float32) -> tune.Problem:
    """The tune.Problem of a scenario's ``[tune]`` sections (module docstring); ``check`` first, so
    that every error is raised before anything is compiled."""
    check(doc)
    train = scenario_lib.build(training_document(doc), dtype)
    flown = scenario_lib.build(validation_document(doc), dtype)
    train_values = scenario_lib.values(doc, "tune.train")
    validation_values = scenario_lib.values(doc, "tune.validation")
    width = _law(doc).width
    return tune.Problem(
        controller=train.controller,
        config=train.config,
        gains=train.gains,
        bounds=bounds_of(doc, train.gains),
        reference=train.reference,
        train=draw_batch(doc, train, train_values["seed"], train_values["samples"]),
        objective=objective_of(doc),
        validation=draw_batch(doc, flown, validation_values["seed"], validation_values["samples"]),
        validation_controller=flown.controller,
        validation_config=flown.config,
        width=None if width is None else gain_paths.parse(train.gains, width),
    )
