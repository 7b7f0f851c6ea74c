"""Scenario files: TOML in, validated plain dicts, then the pytrees a rollout takes.

A scenario is the built-in "paper" scenario (``jaxquad/config/scenarios/paper.toml``) overlaid with a
user's file (or a scenario of the library ``jaxquad/config/scenarios/``, by name) and ``--set key=value``
overrides (``files``). ``validate`` checks every key against ``jaxquad.config.schema`` and raises
``ScenarioError`` with a one-line message naming the key, the value and what is accepted, before
anything is traced or compiled (``validate``). ``build`` turns a valid scenario into
``Setup(controller, config, gains, plant, reference, x0)`` for a chosen float dtype (``build``).
This module gathers them in one place.
"""

from __future__ import annotations

from jaxquad.config.build import build, own_run
from jaxquad.config.files import apply_overrides, builtin_names, default_scenario, merged, read
from jaxquad.config.keys import ScenarioError
from jaxquad.config.lookup import values
from jaxquad.config.schema import SECTIONS
from jaxquad.config.validate import validate
from jaxquad.sim.setup import Setup

__all__ = [
    "SECTIONS",
    "ScenarioError",
    "Setup",
    "apply_overrides",
    "build",
    "builtin_names",
    "default_scenario",
    "load",
    "own_run",
    "read",
    "validate",
    "values",
]


def load(path=None, overrides=(), gains=None, option: str = "--config") -> dict:
    """A scenario (``files.merged``: the built-in default, the files at ``path``, the gains file
    ``gains``, then ``overrides``), validated; ScenarioError naming the first value not accepted."""
    doc = merged(path, overrides, gains, option)
    validate(doc)
    return doc
