"""Gain tuning by gradient descent through the batched closed loop.

Tuned gains live in an unconstrained space ``u`` (one scalar per gain component) and map into
their bounds ``[low, high]`` by

    x = low + (high − low) σ(u)      for a finite ``high``  (bounded sigmoid)
    x = low + e^u                    for ``high = ∞``       (shifted log)

so every step of the optimiser gives admissible gains. The cost of one sample is a weighted sum of
its metrics (``Objective``); a diverged sample adds a finite ``divergence`` penalty (its metrics
stop at the divergence, so cost and gradient stay finite). Samples are aggregated by their mean,
or by ``cvar``: the mean of the worst ``ceil((1 − α) N)`` samples, the tail a robust design cares
about. Gradients come from reverse mode (``jax.value_and_grad`` through the checkpointed scan:
memory grows with the number of chunks, not of steps) or forward mode (one ``jax.jvp`` per tuned
component, as DiffTune does); ``"auto"`` takes forward mode for at most ``FORWARD_MAX`` components.
The optimiser is optax: ``clip_by_global_norm`` then Adam with a cosine-decayed learning rate,
with an optional safeguard (``Settings.safeguard``) that takes back a step after which a training
sample diverges and halves the step size.
``tune`` runs it, validating on held-out samples and checkpointing atomically (parameters,
optimiser state, history) so that a resumed run ends with the same gains as an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.flatten_util import ravel_pytree

from jaxquad.app import io
from jaxquad.controllers import gains as gain_paths
from jaxquad.math.vector import Vector3, norm
from jaxquad.sim.rollout import rollout

__all__ = [
    "FORWARD_MAX",
    "Batch",
    "Bound",
    "Objective",
    "Settings",
    "TuneError",
    "aggregate",
    "check_bounds",
    "check_settings",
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
]

FORWARD_MAX = 8


class TuneError(ValueError):
    """A tuning setting that is not accepted; the message is one line."""


@dataclass(frozen=True)
class Bound:
    """A tuned gain: its field ``path`` in the gains pytree and its bounds ``low < high`` (``high`` may be inf)."""

    path: tuple
    low: float
    high: float


@dataclass(frozen=True)
class Objective:
    """Weights of a sample's cost and the aggregation over samples.

    cost = position · pos_rms [m] + attitude · att_rms [deg] + transient · pos_rms_run [m]
           + effort · ‖τ_rms‖ [N m] + chattering · ‖TV(τ)/s‖ [N m/s]
           + limits · (guard fraction + relu(ω_peak/rate_limit − 1) + relu(v_peak/speed_limit − 1))
           + divergence · diverged

    ``window``: ``"final"`` scores position and attitude over the final metrics window, ``"run"``
    over the whole run; ``transient`` weighs the whole run's position RMS in either case (so that a
    final-window objective does not buy its accuracy with a slower transient). Effort, chattering
    and the limits are whole-run metrics; the peaks ‖ω‖ and ‖v‖ are what the divergence bounds
    test, so their hinges give the gradient a push away from divergence before it happens.
    ``aggregate``: ``"mean"`` or ``"cvar"`` with tail probability ``1 − alpha``.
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


@dataclass(frozen=True)
class Settings:
    """Optimiser settings: iterations, learning rate (cosine-decayed to ``final_fraction`` of it),
    gradient clipping norm, gradient mode (``"auto"``, ``"reverse"``, ``"forward"``), how often to
    validate and to checkpoint, and ``phi_start``: when given, the switching layer φ of the training
    runs is annealed geometrically, φ_k = φ_start (φ/φ_start)^(k/(K−1)) at iteration k of K, to the
    base gains' φ (None: φ stays). ``safeguard``: a step after which more training samples diverge
    than before it is taken back and retried at half the step size (every later step is halved too);
    the divergence penalty is a jump that no gradient sees coming, and this keeps the descent on the
    near side of it. Off by default: next to a sample on the very edge of divergence (one that a
    step of any size tips over) it halves the step without end."""

    iterations: int = 60
    learning_rate: float = 0.05
    final_fraction: float = 0.1
    clip_norm: float = 1.0
    gradient: str = "auto"
    validate_every: int = 10
    checkpoint_every: int = 5
    phi_start: float | None = None
    safeguard: bool = False
    objective: Objective = field(default_factory=Objective)


def resolve(gains, name: str) -> tuple:
    """The field path of a gain given by its name (``mu1``, ``attitude.mu1``; ``lambda``, ``c1/c2``,
    ``psi_hat(0)`` and ``Lambda_hat(0)`` are aliases); raises TuneError naming what is accepted."""
    try:
        return gain_paths.parse(gains, name)
    except gain_paths.GainPathError as err:
        raise TuneError(f"tune.gains = {err}") from None


def check_bounds(gains, bounds) -> None:
    """Raise TuneError unless every tuned gain starts strictly inside its bounds."""
    for bound in bounds:
        name = ".".join(bound.path)
        if not (0.0 <= bound.low < bound.high) or math.isnan(bound.high):
            raise TuneError(f"tune.bounds.{name} = [{bound.low!r}, {bound.high!r}]: expected 0 <= low < high")
        for value in jax.tree.leaves(gain_paths.get(gains, bound.path)):
            value = float(value)
            if not bound.low < value < bound.high:
                raise TuneError(
                    f"{name} = {value!r}: outside its bounds; expected {bound.low!r} < value < {bound.high!r}"
                )


def check_settings(settings: Settings) -> None:
    """Raise TuneError at the first setting that is not accepted."""
    objective = settings.objective
    checks = [
        (
            "tune.iterations",
            settings.iterations,
            isinstance(settings.iterations, int) and settings.iterations >= 1,
            "an integer >= 1",
        ),
        ("tune.learning_rate", settings.learning_rate, settings.learning_rate > 0.0, "a number > 0"),
        ("tune.clip_norm", settings.clip_norm, settings.clip_norm > 0.0, "a number > 0"),
        (
            "tune.phi_start",
            settings.phi_start,
            settings.phi_start is None or settings.phi_start > 0.0,
            "a number > 0 or none",
        ),
        (
            "tune.gradient",
            settings.gradient,
            settings.gradient in ("auto", "reverse", "forward"),
            "one of 'auto', 'reverse', 'forward'",
        ),
        (
            "tune.objective.aggregate",
            objective.aggregate,
            objective.aggregate in ("mean", "cvar"),
            "one of 'mean', 'cvar'",
        ),
        ("tune.objective.alpha", objective.alpha, 0.0 <= objective.alpha < 1.0, "a number in [0, 1)"),
        ("tune.objective.window", objective.window, objective.window in ("run", "final"), "one of 'run', 'final'"),
    ]
    for name, value, ok, accepted in checks:
        if not ok:
            raise TuneError(f"{name} = {value!r}: expected {accepted}")


def _forward(u, bound: Bound):
    if math.isinf(bound.high):
        return bound.low + jnp.exp(u)
    return bound.low + (bound.high - bound.low) * jax.nn.sigmoid(u)


def _inverse(x, bound: Bound):
    if math.isinf(bound.high):
        return jnp.log(x - bound.low)
    fraction = (x - bound.low) / (bound.high - bound.low)
    return jnp.log(fraction) - jnp.log1p(-fraction)


def to_unconstrained(gains, bounds) -> dict:
    """``{".".join(path): u}`` of the tuned gains (leaves as in the gains: scalars or Vector3s)."""
    return {
        ".".join(b.path): jax.tree.map(lambda x, b=b: _inverse(x, b), gain_paths.get(gains, b.path)) for b in bounds
    }


def to_gains(params: dict, base, bounds):
    """The gains pytree ``base`` with the tuned fields replaced by their values at ``params``."""
    for bound in bounds:
        value = jax.tree.map(lambda u, b=bound: _forward(u, b), params[".".join(bound.path)])
        base = gain_paths.replace(base, bound.path, value)
    return base


def sample_costs(metrics, objective: Objective):
    """Per-sample cost (``Objective``) from batched Metrics; (N,)."""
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
    """Mean of the costs, or their CVaR: the mean of the worst ``ceil((1 − α) N)``."""
    if objective.aggregate == "mean":
        return jnp.mean(costs)
    worst = max(1, math.ceil((1.0 - objective.alpha) * costs.shape[0] - 1e-9))  # 0.3 · 10 is 3, not 4
    return jnp.mean(jax.lax.top_k(costs, worst)[0])


def make_loss(controller, config, bounds, objective: Objective, reference):
    """``loss(params, base_gains, plants, x0s) -> (aggregate cost, batched Metrics)`` over a batch of
    samples; ``base_gains`` gives every gain that is not tuned (an argument, so that changing one,
    as the phi annealing does, compiles nothing)."""

    def loss(params, base_gains, plants, x0s):
        gains = to_gains(params, base_gains, bounds)
        run = lambda plant, x0: rollout(controller, config, gains, plant, reference, x0).metrics
        metrics = jax.vmap(run)(plants, x0s)
        return aggregate(sample_costs(metrics, objective), objective), metrics

    return loss


def make_gradient(loss, params, mode: str):
    """``value_and_grad(params, base_gains, plants, x0s) -> ((cost, metrics), grads)`` in the chosen mode."""
    size = sum(leaf.size for leaf in jax.tree.leaves(params))
    if mode == "auto":
        mode = "forward" if size <= FORWARD_MAX else "reverse"
    if mode == "reverse":
        return jax.value_and_grad(loss, has_aux=True)

    _, unflatten = ravel_pytree(params)

    def value_and_grad(params, base_gains, plants, x0s):
        flat, _ = ravel_pytree(params)
        scalar = lambda v: loss(unflatten(v), base_gains, plants, x0s)
        directional = lambda e: jax.jvp(scalar, (flat,), (e,), has_aux=True)
        value, slopes, metrics = jax.vmap(directional, out_axes=(None, 0, None))(
            jnp.eye(flat.shape[0], dtype=flat.dtype)
        )
        return (value, metrics), unflatten(slopes)

    return value_and_grad


def make_optimizer(settings: Settings):
    """``clip_by_global_norm`` then Adam on a cosine-decayed learning rate."""
    check_settings(settings)
    schedule = optax.cosine_decay_schedule(
        settings.learning_rate, max(1, settings.iterations), alpha=settings.final_fraction
    )
    return optax.chain(optax.clip_by_global_norm(settings.clip_norm), optax.adam(schedule))


class Batch(NamedTuple):
    """Uncertainty samples: ``plants`` (Plant) and ``x0s`` (PlantState) with a leading sample axis."""

    plants: Any
    x0s: Any


def _checkpoint_path(out_dir):
    return Path(out_dir) / "checkpoint.npz"


def _save(out_dir, iteration: int, state, history: list) -> None:
    """One atomic file: the iteration, every leaf of ``state`` and the history."""
    arrays = {f"leaf_{i:04d}": np.asarray(leaf) for i, leaf in enumerate(jax.tree.leaves(state))}
    io.write_npz(
        _checkpoint_path(out_dir),
        {**arrays, "iteration": np.asarray(iteration), "history": np.asarray(json.dumps(io.to_jsonable(history)))},
    )


def _load(out_dir, state):
    """``(iteration, state, history)`` from a checkpoint whose state is shaped like ``state``."""
    with np.load(_checkpoint_path(out_dir)) as data:
        leaves, structure = jax.tree.flatten(state)
        restored = [jnp.asarray(data[f"leaf_{i:04d}"], jnp.asarray(leaf).dtype) for i, leaf in enumerate(leaves)]
        return int(data["iteration"]), jax.tree.unflatten(structure, restored), json.loads(str(data["history"]))


def mean_metrics(metrics) -> dict:
    """Sample means of the scalar metrics over the non-diverged samples, and the diverged count."""
    ok = ~np.asarray(metrics.diverged)
    out = {"diverged": int(np.sum(~ok))}
    for name in ("pos_rms", "pos_rms_window", "att_rms_deg", "att_rms_window_deg", "thrust_rms"):
        values = np.asarray(getattr(metrics, name))
        out[name] = float(np.mean(values[ok])) if ok.any() else float("nan")
    torque = np.linalg.norm(np.asarray(metrics.torque_rms), axis=-1)
    out["torque_rms"] = float(np.mean(torque[ok])) if ok.any() else float("nan")
    return out


def safeguard(start, reached, scale, enabled: bool = True):
    """The step's starting point: ``(point, scale, rejected)``.

    ``start`` and ``reached`` are ``(params, optimiser state, gradient, loss, diverged count)`` at
    the start and at the end of the last step. When ``reached`` has more diverged training samples
    than ``start`` (and ``enabled``), the step is taken back: ``start`` with half the ``scale``;
    otherwise ``reached`` with the same scale.
    """
    if enabled and int(reached[4]) > int(start[4]):
        return start, scale / 2, True
    return reached, scale, False


def phi_schedule(settings: Settings, phi_final: float, iteration: int) -> float:
    """φ of the training runs at ``iteration`` (0-based; ``Settings``)."""
    if settings.phi_start is None:
        return phi_final
    fraction = iteration / max(1, settings.iterations - 1)
    return settings.phi_start * (phi_final / settings.phi_start) ** fraction


def tune(
    controller,
    config,
    base_gains,
    bounds,
    settings: Settings,
    reference,
    train: Batch,
    validation: Batch | None = None,
    validation_config=None,
    validation_controller=None,
    out_dir=None,
    resume=False,
    progress: Callable | None = None,
    time_limit: float | None = None,
    width: tuple | None = ("attitude", "phi"),
) -> dict:
    """Minimise the objective over ``train`` (module docstring); validate on ``validation``.

    Args:
        controller: Controller of the training runs (a smooth switching law); config: their SimConfig
            (``log_every`` is set to 0).
        base_gains: the starting gains (and the values of every gain not tuned).
        bounds: tuple of Bound, the tuned gains.
        settings: Settings.
        reference: the trajectories.Reference flown by every sample.
        train, validation: Batch of samples.
        validation_config, validation_controller: SimConfig and Controller of the validation runs
            (default: those of training), at the base gains' φ: the law that will be flown.
        out_dir: directory of ``checkpoint.npz`` (every ``settings.checkpoint_every`` iterations)
            and ``history.json``; None keeps nothing on disk.
        resume: continue from ``out_dir``'s checkpoint when there is one.
        progress: called as ``progress(record)`` after each iteration (a dict, see Returns).
        time_limit: stop after the first iteration that ends more than this many seconds after the
            start (compilation included); None runs every iteration.
        width: field path of the switching law's boundary-layer width that ``settings.phi_start``
            anneals (None: a law without one; ``phi_start`` must then be None).

    Returns:
        ``{"gains", "params", "best", "history"}``: the final gains pytree and their unconstrained
        values; ``best`` ``{"iteration", "gains", "params"}`` the validated iterate of lowest
        validation loss (the last one without validation); ``history`` one record per iteration
        (``iteration``, ``loss`` and ``diverged`` (training samples) at its start, ``rejected`` when
        the safeguard took the last step back, ``grad_norm``, ``step_scale``, ``phi``, ``gains``
        by name after its step, ``seconds``; ``validation`` with the loss and metric means where
        validated).
    """
    optimizer = make_optimizer(settings)  # checks the settings
    check_bounds(base_gains, bounds)
    if width is None and settings.phi_start is not None:
        raise TuneError(
            f"tune.phi_start = {settings.phi_start!r}: this law has no switching width to anneal; expected none"
        )
    objective = settings.objective
    quiet = dataclasses.replace(config, log_every=0)
    loss = make_loss(controller, quiet, bounds, objective, reference)
    params = to_unconstrained(base_gains, bounds)
    value_and_grad = jax.jit(make_gradient(loss, params, settings.gradient))
    evaluate = None
    if validation is not None:
        val_config = dataclasses.replace(validation_config or config, log_every=0)
        evaluate = jax.jit(make_loss(validation_controller or controller, val_config, bounds, objective, reference))
    phi_final = None if width is None else float(gain_paths.get(base_gains, width))
    dtype = jax.tree.leaves(params)[0].dtype
    opt_state = optimizer.init(params)
    # (params, optimiser state, best validated params, the step's starting point (params, optimiser
    # state, gradient, loss, diverged count) for the safeguard, step scale)
    start_point = (
        params,
        opt_state,
        jax.tree.map(jnp.zeros_like, params),
        jnp.asarray(math.inf, dtype),
        jnp.asarray(np.iinfo(np.int32).max, jnp.int32),
    )
    state = (params, opt_state, params, start_point, jnp.asarray(1.0, dtype))
    start, history = 0, []
    if resume and out_dir is not None and _checkpoint_path(out_dir).exists():
        start, state, history = _load(out_dir, state)

    def gains_of(params):
        gains = to_gains(params, base_gains, bounds)
        return {".".join(b.path): io.to_jsonable(gain_paths.get(gains, b.path)) for b in bounds}

    @jax.jit
    def apply(grads, opt_state, params, scale):
        # optax's Adam bias correction raises a Python float to an int32 count, which strict
        # dtype promotion refuses; the promotion it needs is the standard one.
        with jax.numpy_dtype_promotion("standard"):
            updates, opt_state = optimizer.update(grads, opt_state, params)
            return optax.apply_updates(params, jax.tree.map(lambda u: scale * u, updates)), opt_state

    def best_loss():
        losses = [r["validation"]["loss"] for r in history if "validation" in r]
        return min(losses) if losses else math.inf

    tic = time.perf_counter()
    for iteration in range(start, settings.iterations):
        params, opt_state, best, start_point, scale = state
        phi = phi_schedule(settings, phi_final, iteration)
        training_gains = base_gains if width is None else gain_paths.replace(base_gains, width, jnp.asarray(phi, dtype))
        (value, metrics), grads = value_and_grad(params, training_gains, train.plants, train.x0s)
        diverged = jnp.sum(metrics.diverged.astype(jnp.int32))
        record = {"iteration": iteration + 1, "loss": float(value), "diverged": int(diverged), "phi": phi}
        start_point, scale, rejected = safeguard(
            start_point, (params, opt_state, grads, value, diverged), scale, settings.safeguard
        )
        if rejected:
            record["rejected"] = True
        params, opt_state, grads, value, diverged = start_point
        params, opt_state = apply(grads, opt_state, params, scale)
        flat_grads = ravel_pytree(grads)[0]
        record.update(
            {
                "grad_norm": float(jnp.sqrt(flat_grads @ flat_grads)),
                "step_scale": float(scale),
                "gains": gains_of(params),
                "seconds": time.perf_counter() - tic,
            }
        )
        last = iteration + 1 == settings.iterations
        if evaluate is not None and ((iteration + 1) % settings.validate_every == 0 or last):
            val_value, val_metrics = evaluate(params, base_gains, validation.plants, validation.x0s)
            val_value = float(val_value)
            if val_value < best_loss():
                best = params
            record["validation"] = {"loss": val_value, **mean_metrics(val_metrics)}
        elif evaluate is None:
            best = params
        state = (params, opt_state, best, start_point, scale)
        history.append(record)
        if out_dir is not None and ((iteration + 1) % settings.checkpoint_every == 0 or last):
            _save(out_dir, iteration + 1, state, history)
        if progress is not None:
            progress(record)
        if time_limit is not None and record["seconds"] > time_limit:
            break
    if out_dir is not None:
        io.write_json(Path(out_dir) / "history.json", history)
    params, _, best, _, _ = state
    validated = [r for r in history if "validation" in r]
    best_iteration = (
        min(validated, key=lambda r: r["validation"]["loss"])["iteration"] if validated else settings.iterations
    )
    return {
        "gains": to_gains(params, base_gains, bounds),
        "params": params,
        "history": history,
        "best": {"iteration": best_iteration, "params": best, "gains": to_gains(best, base_gains, bounds)},
    }
