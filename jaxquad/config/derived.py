"""Derived runs of a scenario: the same scenario over another horizon or step, its relations checked,
whose errors name the section that asked for it (a study's ``[tune.train]``, ``[worst_case]``)."""

from __future__ import annotations

from jaxquad.config import scenario as scenario_lib
from jaxquad.config.typed import Scenario

__all__ = ["derived", "horizon_changes"]


def horizon_changes(scenario: Scenario, duration: float, dt: float | None = None) -> dict:
    """Integration and metrics settings of an unlogged run over ``duration`` [s] (and step ``dt`` [s]):
    the metrics window and the settling time are shortened to fit it."""
    metrics = scenario.metrics
    changes = {
        "integration.duration": duration,
        "metrics.window": min(metrics.window, duration),
        "metrics.settle_time": min(metrics.settle_time, duration),
        "output.trajectory": False,
        "output.figures": False,
    }
    if dt is not None:
        changes["integration.dt"] = dt
    return changes


def derived(scenario: Scenario, changes: dict, section: str) -> Scenario:
    """``scenario`` with ``changes``, its relations checked (``relations``); its errors name ``[section]``."""
    try:
        return scenario_lib.relations(scenario.with_(changes))
    except scenario_lib.ScenarioError as err:
        raise scenario_lib.ScenarioError(f"[{section}] gives a run that is not accepted: {err}") from None
