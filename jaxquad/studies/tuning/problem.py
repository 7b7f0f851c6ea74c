"""What a tuning run minimises: the closed loop, the tuned gains, the objective and the samples."""

from __future__ import annotations

from typing import Any, NamedTuple

from jaxquad.controllers.base import Controller
from jaxquad.sim.rollout import SimConfig
from jaxquad.studies.tuning.bounds import check_bounds
from jaxquad.studies.tuning.errors import TuneError
from jaxquad.studies.tuning.objective import Objective, check_objective
from jaxquad.studies.tuning.optimizer import Settings, check_settings
from jaxquad.trajectories import Reference

__all__ = ["Batch", "Problem", "check"]


class Batch(NamedTuple):
    """Uncertainty samples: ``plants`` (Plant) and ``x0s`` (PlantState), a leading sample axis on every leaf."""

    plants: Any
    x0s: Any


class Problem(NamedTuple):
    """A tuning problem.

    Attributes:
        controller: the Controller of the training runs (a smooth switching law).
        config: their SimConfig (``log_every`` is set to 0 when tuning).
        gains: the starting gains pytree, and the values of every gain not tuned.
        bounds: tuple of Bound, the tuned gains.
        reference: the trajectories.Reference flown by every sample.
        train: Batch of training samples.
        objective: Objective of the training and the validation runs.
        validation: Batch of held-out samples, or None (no validation).
        validation_controller, validation_config: Controller and SimConfig of the validation runs,
            at the base gains' φ: the law that will be flown (None: those of training).
        width: field path of the training law's switching width φ, which ``Settings.phi_start``
            anneals (None: the law has none, or it is not annealed).
    """

    controller: Controller
    config: SimConfig
    gains: Any
    bounds: tuple
    reference: Reference
    train: Batch
    objective: Objective = Objective()
    validation: Batch | None = None
    validation_controller: Controller | None = None
    validation_config: SimConfig | None = None
    width: tuple | None = None


def check(problem: Problem, settings: Settings) -> None:
    """Raise TuneError at the first setting, objective field or bound that is not accepted (nothing is compiled)."""
    check_settings(settings)
    check_objective(problem.objective)
    check_bounds(problem.gains, problem.bounds)
    if problem.width is None and settings.phi_start is not None:
        raise TuneError(
            f"tune.phi_start = {settings.phi_start!r}: this law has no switching width to anneal; expected none"
        )
