"""jaxquad: a differentiable JAX simulator of a quadrotor's closed loop.

The first controllers are the QABC position loop and QASMC attitude loop of Shevidi & Hashim
(ACC 2024), corrected; ``Dn`` numbers in docstrings refer to ``docs/paper-deviations.md``.
Plant and controllers are pure functions of pytrees; a rollout is one ``lax.scan`` over time and
a batch is a ``vmap`` over samples (in blocks of up to 128 float32 or 64 float64 samples,
``jaxquad.sim.blocks``).

The package is layered, each layer importing only those below it:

* ``app``: the command line, result directories, resuming, figures;
* ``config``: scenario files to the typed objects below (``jaxquad.config.scenario``);
* ``studies``: Monte Carlo studies, comparisons and gain tuning on typed objects;
* ``sim``: the closed loop over time (``rollout``, ``Simulator``) and its metrics;
* ``controllers``: the control laws and the paths of their gains;
* ``plant`` and ``trajectories``: the true vehicle, what the controller does not know, references;
* ``math``: component-form vectors and quaternions, Euler angles, smooth surrogates.

This module is the face a notebook imports (``import jaxquad as jq``): a scenario (``load``,
``build``, ``Scenario``), a run (``rollout``, ``Simulator``, ``named_arrays``), studies
(``montecarlo``, ``sampling``, ``tuning``), the laws a study re-wires (``cascade``, ``qasmc``),
``plotting`` and ``xla_flags``. Its names are
imported on first use, so that importing a module of the package (the command line, which checks
its input before anything of JAX is needed) does not import JAX.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

__version__ = "0.2.0"

if TYPE_CHECKING:
    from jaxquad.app import plotting
    from jaxquad.config.scenario import Scenario, ScenarioError, build, load
    from jaxquad.controllers import cascade, gains, qasmc
    from jaxquad.sim import xla_flags
    from jaxquad.sim.metrics import named_arrays
    from jaxquad.sim.rollout import Plant, Result, SimConfig, Simulator, Trajectory, rollout
    from jaxquad.sim.setup import Setup
    from jaxquad.studies import sampling, tuning
    from jaxquad.studies.montecarlo import Study, montecarlo

# name -> (module, attribute of it; None: the module itself)
_EXPORTS = {
    "Plant": ("jaxquad.sim.rollout", "Plant"),
    "Result": ("jaxquad.sim.rollout", "Result"),
    "Scenario": ("jaxquad.config.scenario", "Scenario"),
    "ScenarioError": ("jaxquad.config.scenario", "ScenarioError"),
    "Setup": ("jaxquad.sim.setup", "Setup"),
    "SimConfig": ("jaxquad.sim.rollout", "SimConfig"),
    "Simulator": ("jaxquad.sim.rollout", "Simulator"),
    "Study": ("jaxquad.studies.montecarlo", "Study"),
    "Trajectory": ("jaxquad.sim.rollout", "Trajectory"),
    "build": ("jaxquad.config.scenario", "build"),
    "cascade": ("jaxquad.controllers.cascade", None),
    "gains": ("jaxquad.controllers.gains", None),
    "load": ("jaxquad.config.scenario", "load"),
    "montecarlo": ("jaxquad.studies.montecarlo", "montecarlo"),
    "named_arrays": ("jaxquad.sim.metrics", "named_arrays"),
    "plotting": ("jaxquad.app.plotting", None),
    "qasmc": ("jaxquad.controllers.qasmc", None),
    "rollout": ("jaxquad.sim.rollout", "rollout"),
    "sampling": ("jaxquad.studies.sampling", None),
    "tuning": ("jaxquad.studies.tuning", None),
    "xla_flags": ("jaxquad.sim.xla_flags", None),
}

__all__ = [
    "Plant",
    "Result",
    "Scenario",
    "ScenarioError",
    "Setup",
    "SimConfig",
    "Simulator",
    "Study",
    "Trajectory",
    "__version__",
    "build",
    "cascade",
    "gains",
    "load",
    "montecarlo",
    "named_arrays",
    "plotting",
    "qasmc",
    "rollout",
    "sampling",
    "tuning",
    "xla_flags",
]


def __getattr__(name: str):
    """The exported ``name``, imported on first use."""
    if name not in _EXPORTS:
        raise AttributeError(f"module 'jaxquad' has no attribute {name!r}")
    module, attribute = _EXPORTS[name]
    value = importlib.import_module(module)
    value = value if attribute is None else getattr(value, attribute)
    globals()[name] = value
    return value


def __dir__() -> list:
    return sorted(set(globals()) | set(_EXPORTS))
