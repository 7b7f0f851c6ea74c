"""The objective: a weighted sum of each sample's metrics, aggregated over the samples by their mean
or their CVaR, and the batched loss of a set of tuned gains."""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jaxquad.math.vector import Vector3, norm
from jaxquad.sim import blocks
from jaxquad.sim.rollout import rollout
from jaxquad.studies.tuning.bounds import to_gains
from jaxquad.studies.tuning.errors import TuneError

__all__ = ["Objective", "aggregate", "barrier", "check_objective", "make_loss", "sample_costs"]


@dataclass(frozen=True)
class Objective:
    """Weights of a sample's cost and the aggregation over samples.

    cost = position · pos_rms [m] + attitude · att_rms [deg] + transient · pos_rms_run [m]
           + effort · ‖τ_rms‖ [N m] + chattering · ‖TV(τ)/s‖ [N m/s]
           + limits · (guard fraction + saturation fraction)
           + barrier · (B(ω_peak/rate_limit) + B(v_peak/speed_limit))
           + rotor_margin · B_rotor(rotor_ratio_pmean)
    B(r) = relu(r − onset)² / (1 − onset)²     (0 below ``barrier_onset`` of a bound, 1 at it; C¹)
    B_rotor: B with ``rotor_onset`` for its onset

    ``rotor_ratio_pmean`` () [-] is the rotor-speed margin over the whole run (``sim.metrics.rotor``):
    the power mean ``(mean_{k,i} r_{k,i}⁸)^{1/8}`` over steps k and rotors i of ``r = |2ω_i − (ω_max +
    ω_min)| / (ω_max − ω_min)``, 0 midway between the speed limits and 1 at either. It grows with the
    time the rotors spend near a limit and how near they come (it is the smooth counterpart of the
    saturation fraction), and its gradient has a share from every step; a plant without a rotor model
    gives 0, and the term with it. Its onset is its own: the ratio's level in hover is the vehicle's
    (0.41 for ``lee434``), not a fraction of a bound.

    ``window``: ``"run"`` (the default) scores position and attitude over the whole run, ``"final"``
    over the final metrics window only, which a loop can game by a violent transient; ``transient``
    weighs the whole run's position RMS in either case. Effort, chattering and the limits are
    whole-run metrics; the peaks ‖ω‖ [rad/s] and ‖v‖ [m/s] are what the divergence bounds test
    (``SimConfig.max_rate``, ``max_speed``: the default limits), so the barrier grows smoothly before a
    sample diverges instead of a penalty that jumps when it does. The guard and saturation fractions
    count steps, so their term jumps; it is off by default, as is the rotor margin. A diverged sample is scored
    pessimistically: its whole-run terms (up to the divergence) whatever ``window`` says, the
    barrier, and the ``divergence`` penalty; never less than that penalty, and finite with a finite
    gradient. ``aggregate``: ``"mean"`` or ``"cvar"``, the mean of the worst ``ceil((1 − alpha) N)``
    of N samples.
    """

    position: float = 1.0
    attitude: float = 0.01
    transient: float = 0.0
    effort: float = 0.02
    chattering: float = 0.0
    limits: float = 0.0
    barrier: float = 1.0
    barrier_onset: float = 0.7
    rotor_margin: float = 0.0
    rotor_onset: float = 0.5
    divergence: float = 10.0
    rate_limit: float = 15.0
    speed_limit: float = 30.0
    window: str = "run"
    aggregate: str = "mean"
    alpha: float = 0.9


def check_objective(objective: Objective) -> None:
    """Raise TuneError at the first field of ``objective`` that is not accepted."""
    checks = [
        ("aggregate", objective.aggregate in ("mean", "cvar"), "one of 'mean', 'cvar'"),
        ("alpha", 0.0 <= objective.alpha < 1.0, "a number in [0, 1)"),
        ("window", objective.window in ("run", "final"), "one of 'run', 'final'"),
        ("barrier_onset", 0.0 <= objective.barrier_onset < 1.0, "a number in [0, 1)"),
        ("rotor_onset", 0.0 <= objective.rotor_onset < 1.0, "a number in [0, 1)"),
    ]
    for name, ok, accepted in checks:
        if not ok:
            raise TuneError(f"tune.objective.{name} = {getattr(objective, name)!r}: expected {accepted}")


def barrier(ratio, onset):
    """``B(r) = relu(r − onset)² / (1 − onset)²`` of a peak's ratio ``r`` to its bound (Objective); any shape."""
    return jnp.square(jax.nn.relu(ratio - onset)) / (1.0 - onset) ** 2


def sample_costs(metrics, objective: Objective):
    """Per-sample cost (``Objective``) from batched Metrics (every field with a leading (N,) axis); (N,)."""
    diverged = metrics.diverged
    final = objective.window == "final"
    position = jnp.where(diverged, metrics.pos_rms, metrics.pos_rms_window) if final else metrics.pos_rms
    attitude = jnp.where(diverged, metrics.att_rms_deg, metrics.att_rms_window_deg) if final else metrics.att_rms_deg
    torque = norm(Vector3.from_array(metrics.torque_rms))
    variation = norm(Vector3.from_array(metrics.torque_variation_rate))
    onset = objective.barrier_onset
    barriers = barrier(metrics.rate_peak / objective.rate_limit, onset) + barrier(
        metrics.speed_peak / objective.speed_limit, onset
    )
    cost = (
        objective.position * position
        + objective.attitude * attitude
        + objective.transient * metrics.pos_rms
        + objective.effort * torque
        + objective.chattering * variation
        + objective.limits * (metrics.guard_fraction + metrics.saturation_fraction)
        + objective.barrier * barriers
        + objective.rotor_margin * barrier(metrics.rotor_ratio_pmean, objective.rotor_onset)
    )
    return cost + objective.divergence * diverged.astype(cost.dtype)


def aggregate(costs, objective: Objective):
    """Mean of the (N,) costs, or their CVaR: the mean of the worst ``ceil((1 − α) N)``; ()."""
    if objective.aggregate == "mean":
        return jnp.mean(costs)
    worst = max(1, math.ceil((1.0 - objective.alpha) * costs.shape[0] - 1e-9))  # 0.3 · 10 is 3, not 4
    return jnp.mean(jax.lax.top_k(costs, worst)[0])


def make_loss(controller, config, bounds, objective: Objective, reference, gains_per_sample: bool = False):
    """``loss(params, base_gains, plants, x0s) -> (aggregate cost, batched Metrics)`` over a batch of
    samples (``plants``, ``x0s`` with a leading sample axis); ``base_gains`` gives every gain that is
    not tuned (an argument, so that changing one, as the φ annealing does, compiles nothing).

    ``gains_per_sample`` hands each sample its own copy of the gains, which is what reverse mode
    wants: a gain's cotangents then add up per sample and are summed over the samples once, after
    the time loop, instead of in every step. Forward mode wants the shared gains: with copies its
    tangents are per sample too (both timed in ``docs/performance.md``).

    The samples run through ``blocks.batched`` as one block (one ``vmap`` of the whole batch): the
    program that reverse and forward mode differentiate stays the one they were measured on, with
    the same bits; blocks of lanes are measured for the forward runs only (``docs/performance.md``).
    """

    def loss(params, base_gains, plants, x0s):
        gains = to_gains(params, base_gains, bounds)
        n_samples = jax.tree.leaves(x0s)[0].shape[0]
        if gains_per_sample:
            gains = jax.tree.map(lambda g: jnp.broadcast_to(g, (n_samples, *jnp.shape(g))), gains)
        run = lambda g, plant, x0: rollout(controller, config, g, plant, reference, x0).metrics
        in_axes = (0 if gains_per_sample else None, 0, 0)
        metrics = blocks.batched(run, in_axes, one_vmap=True)(gains, plants, x0s)
        return aggregate(sample_costs(metrics, objective), objective), metrics

    return loss
