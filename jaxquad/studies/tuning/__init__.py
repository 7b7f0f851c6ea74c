"""Gain tuning by gradient descent through the batched closed loop.

* ``bounds``: the tuned gains (Bound, addressed by gain path) and their bounded parametrisation;
* ``objective``: a sample's cost (Objective), its mean or CVaR over the samples, the batched loss;
* ``gradient``: the loss's gradient in reverse or forward mode;
* ``optimizer``: Settings (``METHODS``), clipped Adam on a cosine schedule, φ annealing and the safeguard;
* ``problem``: Problem (the closed loop, the tuned gains, the objective, the samples) and Batch;
* ``candidates``: the losses at flat vectors, many in one batched call, and their gradients;
* ``method``: the interface of a tuning method; ``descent`` (Adam), ``line_search`` (the batched
  line search, L-BFGS), ``population`` (CMA-ES, random search) and ``hybrid`` implement it;
* ``checkpoint``: the loop's state and the CheckpointStore protocol;
* ``loop``: ``tune``, for every method.

A problem is built in Python, or from a scenario file's ``[tune]`` sections by ``jaxquad.config.tune_plan``::

    problem = tuning.Problem(controller, config, gains, bounds, reference, train=tuning.Batch(plants, x0s))
    result = tuning.tune(problem, tuning.Settings(iterations=20))
"""

from jaxquad.studies.tuning.bounds import Bound, check_bounds, resolve, to_gains, to_unconstrained
from jaxquad.studies.tuning.checkpoint import Checkpoint, CheckpointStore, LoopState
from jaxquad.studies.tuning.diagnostics import SCAN, Landscape, landscape
from jaxquad.studies.tuning.errors import TuneError
from jaxquad.studies.tuning.gradient import FORWARD_MAX, make_gradient
from jaxquad.studies.tuning.loop import Iterate, TuningResult, mean_metrics, tune
from jaxquad.studies.tuning.objective import Objective, aggregate, barrier, check_objective, make_loss, sample_costs
from jaxquad.studies.tuning.optimizer import (
    GRADIENT_METHODS,
    METHODS,
    READS,
    SPREAD,
    Settings,
    StepPoint,
    check_settings,
    make_optimizer,
    phi_schedule,
    safeguard,
    unread,
)
from jaxquad.studies.tuning.problem import Batch, Problem, check

__all__ = [
    "FORWARD_MAX",
    "GRADIENT_METHODS",
    "METHODS",
    "READS",
    "SCAN",
    "SPREAD",
    "Batch",
    "Bound",
    "Checkpoint",
    "CheckpointStore",
    "Iterate",
    "Landscape",
    "LoopState",
    "Objective",
    "Problem",
    "Settings",
    "StepPoint",
    "TuneError",
    "TuningResult",
    "aggregate",
    "barrier",
    "check",
    "check_bounds",
    "check_objective",
    "check_settings",
    "landscape",
    "make_gradient",
    "make_loss",
    "make_optimizer",
    "mean_metrics",
    "phi_schedule",
    "resolve",
    "safeguard",
    "sample_costs",
    "to_gains",
    "to_unconstrained",
    "tune",
    "unread",
]
