"""A scenario's ``[worst_case]`` sections as a typed search: the Box, the flown and smooth set-ups,
the settings and the budget; and the worst case found, written back as a scenario.

The search flies the scenario over ``worst_case.horizon`` at the step ``worst_case.dt``
(``derived.horizon_changes``); the smooth set-up is the same run under the smooth surrogate law
(``surrogate``). The box of each channel (``worst_case_sections``) is made absolute with the nominal
vehicle: ``b_mass`` and ``b_inertia`` are relative already, ``b_force = bound · m0 g`` [N] on each axis
of {I}, ``b_torque,i = bound · J0_ii`` [N m] on each axis of {B}.

``worst_scenario`` is the scenario with the knots found in its ``[truth]`` and ``[disturbance]``
sections (kind ``knots``) and the search's horizon as its duration, at its own step: what
``jaxquad simulate --config worst.toml`` flies.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jaxquad.config import derived, identity, kinds, surrogate
from jaxquad.config import scenario as scenario_lib
from jaxquad.config.files import section
from jaxquad.config.keys import ScenarioError
from jaxquad.config.shown import shown
from jaxquad.config.typed import Scenario
from jaxquad.sim import xla_flags
from jaxquad.studies import worst_case

__all__ = ["SECTIONS", "Plan", "box", "budget", "check", "plan", "search_scenario", "settings", "worst_scenario"]

# The scenario section of each channel's signal.
SECTIONS = {
    "mass": "truth.mass",
    "inertia": "truth.inertia",
    "force": "disturbance.force",
    "torque": "disturbance.torque",
}


def box(scenario: Scenario) -> worst_case.Box:
    """The Box of ``[worst_case.bounds]`` (module docstring); ScenarioError where no channel is searched."""
    bounds, vehicle, search = scenario.worst_case.bounds, scenario.vehicle, scenario.worst_case
    inertia = np.broadcast_to(np.asarray(vehicle.inertia, np.float64), (3,))
    absolute = {
        "mass": [bounds.mass],
        "inertia": [bounds.inertia] * 3,
        "force": [bounds.force * vehicle.mass * vehicle.gravity] * 3,
        "torque": list(bounds.torque * inertia),
    }
    channels = tuple(name for name in worst_case.CHANNELS if bounds.value(name) > 0.0)
    if not channels:
        raise ScenarioError(
            f"worst_case.bounds = {shown(scenario.section('worst_case.bounds').document())}: expected a bound > 0 "
            f"for at least one of {', '.join(worst_case.CHANNELS)}"
        )
    bound = tuple(float(b) for name in channels for b in absolute[name])
    return worst_case.Box(channels, bound, search.knots, search.horizon)


def budget(scenario: Scenario) -> worst_case.Budget:
    """The Budget of ``worst_case.budget`` and ``worst_case.iterations`` (0: no limit; one must be set)."""
    search = scenario.worst_case
    if search.budget == 0.0 and search.iterations == 0:
        raise ScenarioError(
            f"worst_case.budget = {shown(search.budget)}: expected a number of seconds > 0, or "
            "worst_case.iterations > 0 (the search must stop)"
        )
    return worst_case.Budget(search.budget or None, search.iterations or None)


def settings(scenario: Scenario) -> worst_case.Settings:
    """The Settings of ``[worst_case]`` (its keys are the Settings' field names)."""
    return scenario.worst_case.into(worst_case.Settings)


def search_scenario(scenario: Scenario) -> Scenario:
    """The flown run of every candidate: the scenario over the search's horizon and step."""
    search = scenario.worst_case
    return derived.derived(scenario, derived.horizon_changes(scenario, search.horizon, search.dt or None), "worst_case")


class Plan(NamedTuple):
    """What a search needs, made once: the ``scenario``, the ``search`` scenario (flown law), the
    ``problem`` in ``dtype`` (a name), its ``settings`` and ``budget``, and its ``identity``
    (``config.identity.settings``: what a resumed run must share)."""

    scenario: Scenario
    search: Scenario
    problem: worst_case.Problem
    settings: worst_case.Settings
    budget: worst_case.Budget
    dtype: str
    identity: dict


def check(scenario: Scenario) -> tuple:
    """``(search scenario, Box, Budget)``; ScenarioError naming the first key not accepted (nothing is
    built)."""
    return search_scenario(scenario), box(scenario), budget(scenario)


def plan(scenario: Scenario, dtype) -> Plan:
    """The Plan of a scenario's ``[worst_case]`` sections, every error raised before anything is built."""
    search, knots_box, limit = check(scenario)
    name = jnp.dtype(dtype).name
    flown = scenario_lib.build(search, dtype)
    smooth = scenario_lib.build(surrogate.smooth(search), dtype)
    problem = worst_case.Problem(flown, smooth, knots_box, scenario.worst_case.objective)
    setup = identity.settings(scenario, dtype=name, xla_flags=xla_flags.options())
    return Plan(scenario, search, problem, settings(scenario), limit, name, setup)


def worst_scenario(scenario: Scenario, found: worst_case.Found) -> Scenario:
    """The scenario flying the knots ``found`` over the search's horizon at its own step (module
    docstring): each searched channel's section is replaced by a kind ``knots``; the knot values are
    the search's, in its float dtype, written as float64."""
    rows = iter(found.knots())
    changes = derived.horizon_changes(scenario, found.box.horizon)
    del changes["output.trajectory"], changes["output.figures"]
    doc = derived.derived(scenario, changes, "worst_case").document()
    for name in found.box.channels:
        parent, _, leaf = SECTIONS[name].rpartition(".")
        lists = {"values": next(rows)} if worst_case.CHANNELS[name] == 1 else {axis: next(rows) for axis in kinds.AXES}
        table = {"kind": "knots", **{key: [float(v) for v in column] for key, column in lists.items()}}
        section(doc, parent, create=True)[leaf] = {**table, "start": 0.0, "end": found.box.horizon}
    return scenario_lib.validate(doc)
