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

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad.config import derived, identity, laws, surrogate, worst_case_plan
from jaxquad.config import scenario as scenario_lib
from jaxquad.config import study_plan as study_config
from jaxquad.config.shown import shown
from jaxquad.config.study_plan import StudyPlan
from jaxquad.config.typed import Scenario
from jaxquad.controllers import gains as gain_paths
from jaxquad.controllers import qabc_gains
from jaxquad.sim import xla_flags
from jaxquad.sim.setup import Setup
from jaxquad.studies import sampling
from jaxquad.studies import tuning as tune

__all__ = [
    "Plan",
    "bounds_of",
    "check",
    "draw_batch",
    "gains_tables",
    "given_bounds",
    "objective_of",
    "optimizer_settings",
    "plan",
    "switching_laws",
    "training_scenario",
    "validation_scenario",
    "with_gains",
]


def optimizer_settings(scenario: Scenario) -> tune.Settings:
    """The optimiser's Settings of a scenario's ``[tune]`` section (its keys are Settings' field names)."""
    return scenario.tune.into(tune.Settings)


def objective_of(scenario: Scenario) -> tune.Objective:
    """The Objective of a scenario's ``[tune.objective]`` section (its keys are Objective's field names)."""
    return scenario.tune.objective.into(tune.Objective)


def _law(scenario: Scenario) -> laws.Law:
    return laws.LAWS[scenario.controller.kind]


def given_bounds(scenario: Scenario) -> dict:
    """``{gain name: (low, high)}`` of the ``[tune.bounds]`` keys given (of any law)."""
    bounds = scenario.tune.bounds
    return {name: value for name in bounds.schema() if (value := bounds.value(name)) is not None}


def _tuned_bounds(scenario: Scenario) -> dict:
    """``{name: (low, high)}`` of the ``[tune.bounds]`` keys that are gains of the scenario's law
    (a study may bound the gains of several laws, so that one file tunes each with the same budget
    and objective); TuneError when none is."""
    kind = scenario.controller.kind
    given = {name: value for name, value in given_bounds(scenario).items() if name in laws.tunable(kind)}
    if not given:
        raise tune.TuneError(
            f"tune.bounds = {shown(given_bounds(scenario))}: expected at least one tuned gain of controller.kind = "
            f"{shown(kind)}; accepted: {', '.join(laws.tunable(kind))}"
        )
    return given


def bounds_of(scenario: Scenario, gains) -> tuple:
    """One tune.Bound per tuned gain of ``[tune.bounds]`` (``_tuned_bounds``) in the gains pytree ``gains``."""
    return tuple(
        tune.Bound(tune.resolve(gains, name), float(low), float(high), f"tune.bounds.{name}")
        for name, (low, high) in _tuned_bounds(scenario).items()
    )


def with_gains(scenario: Scenario, tables: dict) -> Scenario:
    """``scenario`` with the gains ``tables`` (``gains_tables``) laid over its own."""
    return scenario.with_(identity.flat(tables))


def training_scenario(scenario: Scenario) -> Scenario:
    """The scenario of the training runs (module docstring)."""
    train = scenario.tune.train
    changes = {**derived.horizon_changes(scenario, train.duration, train.dt), **surrogate.changes(scenario)}
    bounds = scenario.divergence
    changes.update({f"divergence.{name}": train.divergence_margin * bounds.value(name) for name in bounds.schema()})
    return derived.derived(scenario, changes, "tune.train")


def validation_scenario(scenario: Scenario, switching: str | None = None) -> Scenario:
    """The scenario of the validation runs (its own law, or ``switching``)."""
    validation = scenario.tune.validation
    changes = derived.horizon_changes(scenario, validation.duration or scenario.integration.duration)
    changes.update({"montecarlo.samples": validation.samples, "montecarlo.seed": validation.seed})
    if switching is not None and _law(scenario).switching is not None:
        changes[_law(scenario).switching] = switching
    return derived.derived(scenario, changes, "tune.validation")


def switching_laws(scenario: Scenario) -> tuple:
    """``(flown, smooth)``: the switching law the scenario flies and the one it is tuned with (both
    None for a law without switching, which flies the same law in training)."""
    key = _law(scenario).switching
    if key is None:
        return None, None
    section, _, name = key.rpartition(".")
    return scenario.section(section).value(name), scenario.tune.switching


def draw_batch(dispersions: tuple, setup: Setup, seed: int, n_samples: int) -> tune.Batch:
    """Samples 0 … n − 1 of ``dispersions`` (``config.dispersion``) under ``seed``, for ``setup``'s horizon."""
    nominal = sampling.Sample(setup.gains, setup.plant, setup.x0)
    batch, _ = sampling.draw_jit(
        jax.random.key(seed), dispersions, nominal, np.arange(n_samples), setup.config.duration
    )
    return tune.Batch(batch.plant, batch.x0)


def gains_tables(gains, scenario: Scenario) -> dict:
    """``{section: {key: value}}`` of a gains pytree of the scenario's law, in the scenario file's keys
    (``laws.tables``; ``power`` becomes ``c1``/``c2`` with the scenario's ``c2``)."""
    return laws.tables(scenario.controller.kind, gains, scenario.section)


class Plan(NamedTuple):
    """What a tuning run of a scenario needs, each part made once: the scenario, its optimiser
    ``settings``, the ``training`` and ``validation`` scenarios (the flown law), the ``problem`` of
    their set-ups in the run's ``dtype`` (a name), the validation study of the default gains
    (``validation_study``: the flown set-up is its ``setup``); ``identity``: the
    whole set-up (``config.identity.settings``: scenario, bounds, optimiser, objective, samples, the
    dtype and the XLA options this process runs with, which change the last bits), as ``run.json``
    and a checkpoint record it; ``search``: the worst-case search of minimax tuning
    (``worst_case_plan.Plan`` of the scenario's ``[worst_case]`` sections; None where
    ``tune.adversary.rounds`` is 0)."""

    scenario: Scenario
    settings: tune.Settings
    training: Scenario
    validation: Scenario
    dtype: str
    problem: tune.Problem
    validation_study: StudyPlan
    identity: dict
    search: worst_case_plan.Plan | None = None


def check(scenario: Scenario) -> tuple:
    """``(training, validation)`` scenarios; ScenarioError or TuneError, naming the key, at the first
    ``[tune]`` setting that is not accepted: the relations between keys, the derived runs and the
    bounds' names (nothing is built or compiled)."""
    train, validation = scenario.tune.train, scenario.tune.validation
    if train.seed == validation.seed:
        raise tune.TuneError(
            f"tune.validation.seed = {shown(validation.seed)}: expected a seed other than "
            f"tune.train.seed = {shown(train.seed)} (validation samples must be held out)"
        )
    settings = optimizer_settings(scenario)
    tune.check_settings(settings)
    tune.check_objective(objective_of(scenario))
    if _law(scenario).width is None and settings.phi_start is not None:
        raise tune.TuneError(
            f"tune.phi_start = {shown(settings.phi_start)}: controller.kind = {shown(scenario.controller.kind)} "
            "has no switching width to anneal; expected none"
        )
    adversary = scenario.tune.adversary
    if adversary.rounds > 0 and settings.iterations % adversary.rounds:
        raise tune.TuneError(
            f"tune.adversary.rounds = {shown(adversary.rounds)}: expected a divisor of tune.iterations = "
            f"{shown(settings.iterations)} (each round runs as many gain iterations)"
        )
    if adversary.rounds > 0 and settings.phi_start is not None:
        raise tune.TuneError(
            f"tune.phi_start = {shown(settings.phi_start)}: expected none with tune.adversary.rounds = "
            f"{shown(adversary.rounds)} (each round would anneal phi again from its start)"
        )
    if adversary.rounds > 0:
        worst_case_plan.check(scenario)
    given = _tuned_bounds(scenario)
    mass = qabc_gains.POSITION.gamma_m.key
    if mass in given and scenario.controller.position.value(mass) == 0.0:
        raise tune.TuneError(
            f"tune.bounds.{mass} = {shown(given[mass])}: controller.position.{mass} = 0 builds the loop "
            f"without mass adaptation; expected a starting controller.position.{mass} > 0 to tune it from"
        )
    return training_scenario(scenario), validation_scenario(scenario)


def plan(scenario: Scenario, dtype, check_study: Callable[[StudyPlan], object] | None = None) -> Plan:
    """The Plan of a scenario's ``[tune]`` sections (module docstring), every error raised before
    anything is compiled: ``check``, the validation study (``check_study``, called with its StudyPlan
    before any sample is drawn: whether its results fit in memory, say), then the bounds against the
    training set-up's gains."""
    training, validation = check(scenario)
    settings, objective = optimizer_settings(scenario), objective_of(scenario)
    name = jnp.dtype(dtype).name
    setup = identity.settings(scenario, dtype=name, xla_flags=xla_flags.options())
    train = scenario_lib.build(training, dtype)
    study = study_config.plan(validation, dtype)  # builds the flown set-up
    if check_study is not None:
        check_study(study)
    flown = study.setup
    bounds = bounds_of(scenario, train.gains)
    tune.check_bounds(train.gains, bounds)
    width = _law(scenario).width
    train_samples, validation_samples = scenario.tune.train, scenario.tune.validation
    problem = tune.Problem(
        controller=train.controller,
        config=train.config,
        gains=train.gains,
        bounds=bounds,
        reference=train.reference,
        train=draw_batch(study.dispersions, train, train_samples.seed, train_samples.samples),
        objective=objective,
        validation=draw_batch(study.dispersions, flown, validation_samples.seed, validation_samples.samples),
        validation_controller=flown.controller,
        validation_config=flown.config,
        width=None if width is None else gain_paths.parse(train.gains, width),
    )
    search = worst_case_plan.plan(scenario, dtype) if scenario.tune.adversary.rounds > 0 else None
    return Plan(scenario, settings, training, validation, name, problem, study, setup, search)
