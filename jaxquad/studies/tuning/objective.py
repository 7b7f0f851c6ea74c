"""The objective: a weighted sum of each sample's metrics, aggregated over the samples by their mean
or their CVaR, and the batched loss of a set of tuned gains."""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jaxquad.math.vector import Vector3, norm
from jaxquad.sim.rollout import rollout
from jaxquad.studies.tuning.bounds import to_gains
from jaxquad.studies.tuning.errors import TuneError

__all__ = ["Objective", "aggregate", "check_objective", "make_loss", "sample_costs"]


@dataclass(frozen=True)
class Objective:
    """Weights of a sample's cost and the aggregation over samples.

    cost = position · pos_rms [m] + attitude · att_rms [deg] + transient · pos_rms_run [m]
           + effort · ‖τ_rms‖ [N m] + chattering · ‖TV(τ)/s‖ [N m/s]
           + limits · (guard fraction + saturation fraction
                       + relu(ω_peak/rate_limit − 1) + relu(v_peak/speed_limit − 1))
           + divergence · diverged

    ``window``: ``"final"`` scores position and attitude over the final metrics window, ``"run"``
    over the whole run; ``transient`` weighs the whole run's position RMS in either case (so that a
    final-window objective does not buy its accuracy with a slower transient). Effort, chattering
    and the limits are whole-run metrics; the peaks ‖ω‖ [rad/s] and ‖v‖ [m/s] are what the
    divergence bounds test, so their hinges give the gradient a push away from divergence before it
    happens. A diverged sample's metrics stop at the divergence, so its cost (with the finite
    ``divergence`` penalty) and gradient stay finite. ``aggregate``: ``"mean"`` or ``"cvar"``, the
    mean of the worst ``ceil((1 − alpha) N)`` of N samples.
    """

    position: float = 1.0
    attitude: float = 0.0
    transient: float = 0.0
    effort: float = 0.0
    chattering: float = 0.0
    limits: float = 0.0
    divergence: float = 10.0
    rate_limit: float = 10.0
    speed_limit: float = 20.0
    window: str = "final"
    aggregate: str = "mean"
    alpha: float = 0.9


def check_objective(objective: Objective) -> None:
    """Raise TuneError at the first field of ``objective`` that is not accepted."""
    checks = [
        ("aggregate", objective.aggregate in ("mean", "cvar"), "one of 'mean', 'cvar'"),
        ("alpha", 0.0 <= objective.alpha < 1.0, "a number in [0, 1)"),
        ("window", objective.window in ("run", "final"), "one of 'run', 'final'"),
    ]
    for name, ok, accepted in checks:
        if not ok:
            raise TuneError(f"tune.objective.{name} = {getattr(objective, name)!r}: expected {accepted}")


def sample_costs(metrics, objective: Objective):
    """Per-sample cost (``Objective``) from batched Metrics (every field with a leading (N,) axis); (N,)."""
    final = objective.window == "final"
    position = metrics.pos_rms_window if final else metrics.pos_rms
    attitude = metrics.att_rms_window_deg if final else metrics.att_rms_deg
    torque = norm(Vector3.from_array(metrics.torque_rms))
    variation = norm(Vector3.from_array(metrics.torque_variation_rate))
    excess = jax.nn.relu(metrics.rate_peak / objective.rate_limit - 1.0) + jax.nn.relu(
        metrics.speed_peak / objective.speed_limit - 1.0
    )
    cost = (
        objective.position * position
        + objective.attitude * attitude
        + objective.transient * metrics.pos_rms
        + objective.effort * torque
        + objective.chattering * variation
        + objective.limits * (metrics.guard_fraction + metrics.saturation_fraction + excess)
    )
    return cost + objective.divergence * metrics.diverged.astype(cost.dtype)


def aggregate(costs, objective: Objective):
    """Mean of the (N,) costs, or their CVaR: the mean of the worst ``ceil((1 − α) N)``; ()."""
    if objective.aggregate == "mean":
        return jnp.mean(costs)
    worst = max(1, math.ceil((1.0 - objective.alpha) * costs.shape[0] - 1e-9))  # 0.3 · 10 is 3, not 4
    return jnp.mean(jax.lax.top_k(costs, worst)[0])


def make_loss(controller, config, bounds, objective: Objective, reference):
    """``loss(params, base_gains, plants, x0s) -> (aggregate cost, batched Metrics)`` over a batch of
    samples (``plants``, ``x0s`` with a leading sample axis); ``base_gains`` gives every gain that is
    not tuned (an argument, so that changing one, as the φ annealing does, compiles nothing)."""

    def loss(params, base_gains, plants, x0s):
        gains = to_gains(params, base_gains, bounds)
        run = lambda plant, x0: rollout(controller, config, gains, plant, reference, x0).metrics
        metrics = jax.vmap(run)(plants, x0s)
        return aggregate(sample_costs(metrics, objective), objective), metrics

    return loss
