"""What a worst-case search maximises: a metric of the flown loop as a function of the knots z.

``Problem(flown, smooth, box, objective)``: ``flown`` is the set-up whose law is scored (the
scenario's own law at the search's step and horizon), ``smooth`` the same run under the smooth
surrogate law that tuning trains on (``config.surrogate``: tanh switching, the smooth singularity
guard), whose cost is a smooth function of z, so its gradient is the slope the search climbs. Each
candidate's cost is a ``Metrics`` field (``objective``, e.g. ``pos_rms_window``: the final-window
position RMS [m]); a candidate that diverges is worse than any that does not (``Score.key``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad.sim import blocks
from jaxquad.sim.rollout import rollout
from jaxquad.sim.setup import Setup
from jaxquad.studies.worst_case.box import Box, plant_with, values

__all__ = ["Problem", "Score", "ascent_direction", "cost", "jit", "scores"]


class Problem(NamedTuple):
    """The flown and smooth set-ups (identical but for the law), the Box, the objective's metric name."""

    flown: Setup
    smooth: Setup
    box: Box
    objective: str


class Score(NamedTuple):
    """Costs of candidates: ``cost`` (B,) the objective's value, ``diverged`` (B,) bool."""

    cost: np.ndarray
    diverged: np.ndarray

    def key(self) -> np.ndarray:
        """(B,) the ranking value: the cost, +inf where the candidate diverged (worse than any)."""
        return np.where(self.diverged, np.inf, self.cost)


def cost(setup: Setup, box: Box, objective: str, z):
    """``(cost (), diverged ())`` of one candidate z (C, N) flown on ``setup``."""
    plant = plant_with(box, setup.plant, values(box, z))
    metrics = rollout(setup.controller, setup.config, setup.gains, plant, setup.reference, setup.x0).metrics
    return getattr(metrics, objective), metrics.diverged


def jit(fun: Callable, name: str) -> Callable:
    """The default compiler of a search's programs: ``jax.jit`` (``name`` names the program for a
    compiler that keeps programs, such as ``app.exported.programs``)."""
    return jax.jit(fun)


def scores(problem: Problem, compiler: Callable = jit):
    """A compiled ``z (B, C, N) -> (cost (B,), diverged (B,))`` of candidates flown on the flown law, in
    blocks of lanes (``blocks.batched``); ``compiler(fun, name)`` compiles it (default ``jit``)."""
    one = lambda z: cost(problem.flown, problem.box, problem.objective, z)
    return compiler(blocks.batched(one, (0,)), "scores")


def ascent_direction(problem: Problem):
    """``z (R, C, N) -> (smooth cost (R,), ∇_z smooth cost (R, C, N))`` of R independent points."""

    def one(z):
        (value, _), grad = jax.value_and_grad(
            lambda z: cost(problem.smooth, problem.box, problem.objective, z), has_aux=True
        )(z)
        return value, jnp.where(jnp.all(jnp.isfinite(grad)), grad, 0.0)

    return jax.vmap(one)
