"""The smooth surrogate of a scenario's law: the run whose cost is a smooth function of what it is
differentiated by, which gain tuning trains on and a worst-case search climbs.

Two parts of the flown law make the loop's cost rough: the attitude law's switching term (``sign``,
or a boundary layer ``sat`` whose slope jumps at its edges) and the hard singularity guard (the
desired attitude's rate jumps where it engages). The surrogate flies ``tune.switching`` (``tanh`` by
default) and ``tune.guard`` (``smooth``) instead; everything else is the scenario's.
"""

from __future__ import annotations

from jaxquad.config import laws
from jaxquad.config.typed import Scenario

__all__ = ["changes", "smooth"]


def changes(scenario: Scenario) -> dict:
    """``{dotted key: value}`` that turn the scenario's law into its smooth surrogate (module docstring)."""
    law = laws.LAWS[scenario.controller.kind]
    made = {} if law.switching is None else {law.switching: scenario.tune.switching}
    made[law.guard] = scenario.tune.guard
    return made


def smooth(scenario: Scenario) -> Scenario:
    """The scenario flying its smooth surrogate law."""
    return scenario.with_(changes(scenario))
