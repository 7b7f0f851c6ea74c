"""Scenario files: TOML in, one typed Scenario out, then the pytrees a rollout takes.

A scenario is the built-in "paper" scenario (``jaxquad/config/scenarios/paper.toml``) overlaid with a
user's file (or a scenario of the library ``jaxquad/config/scenarios/``, by name) and ``--set key=value``
overrides (``files``). ``validate`` checks every key against ``jaxquad.config.schema`` and raises
``ScenarioError`` with a one-line message naming the key, the value and what is accepted, before
anything is traced or compiled, and gives the ``Scenario``: frozen sections, one dataclass each
(``typed``). A derived run is ``scenario.with_({...})``, checked by ``relations``. ``build`` turns a
Scenario into ``Setup(controller, config, gains, plant, reference, x0)`` for a chosen float dtype.
This module gathers them in one place.
"""

from __future__ import annotations

from jaxquad.config.build import build
from jaxquad.config.files import apply_overrides, builtin_names, default_scenario, merged, read
from jaxquad.config.keys import ScenarioError
from jaxquad.config.typed import Scenario, Section
from jaxquad.config.validate import relations, validate
from jaxquad.sim.setup import Setup

__all__ = [
    "Scenario",
    "ScenarioError",
    "Section",
    "Setup",
    "apply_overrides",
    "build",
    "builtin_names",
    "default_scenario",
    "load",
    "read",
    "relations",
    "validate",
]


def load(path=None, overrides=(), gains=None, option: str = "--config", given_as: dict | None = None) -> Scenario:
    """The Scenario of ``files.merged`` (the built-in default, the files at ``path``, the gains file
    ``gains``, then ``overrides``); ScenarioError naming the first value not accepted (a key that a
    command-line option set, in ``given_as``, by that option)."""
    return validate(merged(path, overrides, gains, option), given_as)
