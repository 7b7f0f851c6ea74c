"""jaxquad: a differentiable JAX simulator of a quadrotor's closed loop.

The first controllers are the QABC position loop and QASMC attitude loop of Shevidi & Hashim
(ACC 2024), corrected; ``Dn`` numbers in docstrings refer to ``docs/paper-deviations.md``.
Plant and controllers are pure functions of pytrees; a rollout is one ``lax.scan`` over time and
a batch is one ``vmap`` over samples.

The package is layered, each layer importing only those below it:

* ``app``: the command line, result directories, resuming, figures;
* ``config``: scenario files to the typed objects below (``jaxquad.config.scenario``);
* ``studies``: Monte Carlo studies, comparisons and gain tuning on typed objects;
* ``sim``: the closed loop over time (``rollout``, ``Simulator``) and its metrics;
* ``controllers``: the control laws and the paths of their gains;
* ``plant`` and ``trajectories``: the true vehicle, what the controller does not know, references;
* ``math``: component-form vectors and quaternions, Euler angles, smooth surrogates.

This module gathers what a notebook needs to run and study a closed loop in Python.
"""

__version__ = "0.2.0"

from jaxquad.controllers import gains
from jaxquad.sim.rollout import Plant, Result, SimConfig, Simulator, Trajectory, rollout
from jaxquad.sim.setup import Setup
from jaxquad.studies import sampling, tuning
from jaxquad.studies.montecarlo import Study, montecarlo

__all__ = [
    "Plant",
    "Result",
    "Setup",
    "SimConfig",
    "Simulator",
    "Study",
    "Trajectory",
    "__version__",
    "gains",
    "montecarlo",
    "rollout",
    "sampling",
    "tuning",
]
