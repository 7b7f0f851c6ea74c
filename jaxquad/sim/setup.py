"""The arguments of one closed-loop run, bundled: what a scenario builds and a study varies."""

from __future__ import annotations

from typing import Any, NamedTuple

from jaxquad.controllers.base import Controller
from jaxquad.plant.dynamics import PlantState
from jaxquad.sim.rollout import Plant, SimConfig
from jaxquad.trajectories import Reference

__all__ = ["Setup"]


class Setup(NamedTuple):
    """Everything a rollout takes.

    Attributes:
        controller: the control law (``Controller``; static).
        config: ``SimConfig`` (static).
        gains: the law's gains pytree.
        plant: ``Plant``, the true vehicle.
        reference: the ``Reference`` trajectory.
        x0: ``PlantState`` at t = 0.
    """

    controller: Controller
    config: SimConfig
    gains: Any
    plant: Plant
    reference: Reference
    x0: PlantState
