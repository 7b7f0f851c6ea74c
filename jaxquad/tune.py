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
The optimiser is optax: ``clip_by_global_norm`` then Adam with a cosine-decayed learning rate.
``tune`` runs it, validating on held-out samples and checkpointing atomically (parameters,
optimiser state, history) so that a resumed run ends with the same gains as an uninterrupted one.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, NamedTuple, Optional

import jax
import jax.numpy as jnp
import numpy as np
import optax
from jax.flatten_util import ravel_pytree

from jaxquad import io
from jaxquad.rollout import rollout
from jaxquad.vector import Vector3, norm

__all__ = [
    "TuneError",
    "Bound",
    "Objective",
    "Settings",
    "GAIN_ALIASES",
    "resolve",
    "check_bounds",
    "check_settings",
    "to_unconstrained",
    "to_gains",
    "sample_costs",
    "aggregate",
    "make_loss",
    "make_gradient",
    "make_optimizer",
    "Batch",
    "tune",
    "FORWARD_MAX",
]

FORWARD_MAX = 8
GAIN_ALIASES = {"lambda": "lam", "c1/c2": "power", "psi_hat(0)": "psi_hat0", "Lambda_hat(0)": "Lambda_hat0"}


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

    cost = position · pos_rms [m] + attitude · att_rms [deg] + effort · ‖τ_rms‖ [N m]
           + chattering · ‖TV(τ)/s‖ [N m/s] + limits · guard fraction + divergence · diverged

    ``window``: ``"run"`` scores the whole run, ``"final"`` the final metrics window.
    ``aggregate``: ``"mean"`` or ``"cvar"`` with tail probability ``1 − alpha``.
    """

    position: float = 1.0
    attitude: float = 0.0
    effort: float = 0.0
    chattering: float = 0.0
    limits: float = 0.0
    divergence: float = 10.0
    window: str = "run"
    aggregate: str = "mean"
    alpha: float = 0.9


@dataclass(frozen=True)
class Settings:
    """Optimiser settings: iterations, learning rate (cosine-decayed to ``final_fraction`` of it),
    gradient clipping norm, gradient mode (``"auto"``, ``"reverse"``, ``"forward"``), and how often
    to validate and to checkpoint."""

    iterations: int = 60
    learning_rate: float = 0.05
    final_fraction: float = 0.1
    clip_norm: float = 1.0
    gradient: str = "auto"
    validate_every: int = 10
    checkpoint_every: int = 5
    objective: Objective = field(default_factory=Objective)


def _fields(tree, prefix=()):
    """(path, leaf) for every gains field; Vector3s count as one field."""
    if isinstance(tree, tuple) and hasattr(tree, "_fields") and not isinstance(tree, Vector3):
        for name in tree._fields:
            yield from _fields(getattr(tree, name), prefix + (name,))
    else:
        yield prefix, tree


def resolve(gains, name: str) -> tuple:
    """The field path of a gain given by its name (``mu1``, ``attitude.mu1``; ``lambda`` and ``c1/c2``
    are aliases of ``lam`` and ``power``); raises TuneError naming what is accepted."""
    wanted = tuple(GAIN_ALIASES.get(part, part) for part in GAIN_ALIASES.get(name, name).split("."))
    paths = [path for path, _ in _fields(gains)]
    matches = [path for path in paths if path[-len(wanted):] == wanted]
    if len(matches) != 1:
        accepted = ", ".join(".".join(p) for p in paths)
        why = "unknown gain" if not matches else "ambiguous gain"
        raise TuneError(f"tune.gains = {name!r}: {why}; accepted: {accepted}")
    return matches[0]


def _get(gains, path):
    for name in path:
        gains = getattr(gains, name)
    return gains


def _set(gains, path, value):
    if not path:
        return value
    return gains._replace(**{path[0]: _set(getattr(gains, path[0]), path[1:], value)})


def check_bounds(gains, bounds) -> None:
    """Raise TuneError unless every tuned gain starts strictly inside its bounds."""
    for bound in bounds:
        name = ".".join(bound.path)
        if not (0.0 <= bound.low < bound.high) or math.isnan(bound.high):
            raise TuneError(f"tune.bounds.{name} = [{bound.low!r}, {bound.high!r}]: expected 0 <= low < high")
        for value in jax.tree.leaves(_get(gains, bound.path)):
            value = float(value)
            if not bound.low < value < bound.high:
                raise TuneError(f"{name} = {value!r}: outside its bounds; expected {bound.low!r} < value < "
                                f"{bound.high!r}")


def check_settings(settings: Settings) -> None:
    """Raise TuneError at the first setting that is not accepted."""
    objective = settings.objective
    checks = [
        ("tune.iterations", settings.iterations, isinstance(settings.iterations, int) and settings.iterations >= 1,
         "an integer >= 1"),
        ("tune.learning_rate", settings.learning_rate, settings.learning_rate > 0.0, "a number > 0"),
        ("tune.clip_norm", settings.clip_norm, settings.clip_norm > 0.0, "a number > 0"),
        ("tune.gradient", settings.gradient, settings.gradient in ("auto", "reverse", "forward"),
         "one of 'auto', 'reverse', 'forward'"),
        ("tune.objective.aggregate", objective.aggregate, objective.aggregate in ("mean", "cvar"),
         "one of 'mean', 'cvar'"),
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
    return {".".join(b.path): jax.tree.map(lambda x, b=b: _inverse(x, b), _get(gains, b.path)) for b in bounds}


def to_gains(params: dict, base, bounds):
    """The gains pytree ``base`` with the tuned fields replaced by their values at ``params``."""
    for bound in bounds:
        value = jax.tree.map(lambda u, b=bound: _forward(u, b), params[".".join(bound.path)])
        base = _set(base, bound.path, value)
    return base


def sample_costs(metrics, objective: Objective):
    """Per-sample cost (``Objective``) from batched Metrics; (N,)."""
    final = objective.window == "final"
    position = metrics.pos_rms_window if final else metrics.pos_rms
    attitude = metrics.att_rms_window_deg if final else metrics.att_rms_deg
    torque = norm(Vector3.from_array(metrics.torque_rms))
    variation = norm(Vector3.from_array(metrics.torque_variation_rate))
    cost = (objective.position * position + objective.attitude * attitude + objective.effort * torque
            + objective.chattering * variation + objective.limits * metrics.guard_fraction)
    return cost + objective.divergence * metrics.diverged.astype(cost.dtype)


def aggregate(costs, objective: Objective):
    """Mean of the costs, or their CVaR: the mean of the worst ``ceil((1 − α) N)``."""
    if objective.aggregate == "mean":
        return jnp.mean(costs)
    worst = max(1, math.ceil((1.0 - objective.alpha) * costs.shape[0] - 1e-9))  # 0.3 · 10 is 3, not 4
    return jnp.mean(jax.lax.top_k(costs, worst)[0])


def make_loss(controller, config, base_gains, bounds, objective: Objective, reference):
    """``loss(params, plants, x0s) -> (aggregate cost, batched Metrics)`` over a batch of samples."""

    def loss(params, plants, x0s):
        gains = to_gains(params, base_gains, bounds)
        run = lambda plant, x0: rollout(controller, config, gains, plant, reference, x0).metrics  # noqa: E731
        metrics = jax.vmap(run)(plants, x0s)
        return aggregate(sample_costs(metrics, objective), objective), metrics

    return loss


def make_gradient(loss, params, mode: str):
    """``value_and_grad(params, plants, x0s) -> ((cost, metrics), grads)`` in the chosen mode."""
    size = sum(leaf.size for leaf in jax.tree.leaves(params))
    if mode == "auto":
        mode = "forward" if size <= FORWARD_MAX else "reverse"
    if mode == "reverse":
        return jax.value_and_grad(loss, has_aux=True)

    _, unflatten = ravel_pytree(params)

    def value_and_grad(params, plants, x0s):
        flat, _ = ravel_pytree(params)
        scalar = lambda v: loss(unflatten(v), plants, x0s)  # noqa: E731
        directional = lambda e: jax.jvp(scalar, (flat,), (e,), has_aux=True)  # noqa: E731
        value, slopes, metrics = jax.vmap(directional, out_axes=(None, 0, None))(jnp.eye(flat.shape[0], dtype=flat.dtype))
        return (value, metrics), unflatten(slopes)

    return value_and_grad


def make_optimizer(settings: Settings):
    """``clip_by_global_norm`` then Adam on a cosine-decayed learning rate."""
    check_settings(settings)
    schedule = optax.cosine_decay_schedule(settings.learning_rate, max(1, settings.iterations),
                                           alpha=settings.final_fraction)
    return optax.chain(optax.clip_by_global_norm(settings.clip_norm), optax.adam(schedule))


class Batch(NamedTuple):
    """Uncertainty samples: ``plants`` (Plant) and ``x0s`` (PlantState) with a leading sample axis."""

    plants: Any
    x0s: Any


def _checkpoint_path(out_dir):
    return Path(out_dir) / "checkpoint.npz"


def _save(out_dir, iteration: int, params, opt_state, history: list) -> None:
    """One atomic file: the iteration, every leaf of (params, optimiser state) and the history."""
    leaves = jax.tree.leaves((params, opt_state))
    arrays = {f"leaf_{i:04d}": np.asarray(leaf) for i, leaf in enumerate(leaves)}
    io.write_npz(_checkpoint_path(out_dir), {**arrays, "iteration": np.asarray(iteration),
                                             "history": np.asarray(json.dumps(io.to_jsonable(history)))})


def _load(out_dir, params, opt_state):
    """``(iteration, params, opt_state, history)`` from a checkpoint shaped like ``(params, opt_state)``."""
    with np.load(_checkpoint_path(out_dir)) as data:
        leaves, structure = jax.tree.flatten((params, opt_state))
        restored = [jnp.asarray(data[f"leaf_{i:04d}"], jnp.asarray(leaf).dtype) for i, leaf in enumerate(leaves)]
        params, opt_state = jax.tree.unflatten(structure, restored)
        return int(data["iteration"]), params, opt_state, json.loads(str(data["history"]))


def _mean_metrics(metrics) -> dict:
    """Sample means of the scalar metrics over the non-diverged samples, and the diverged count."""
    ok = ~np.asarray(metrics.diverged)
    out = {"diverged": int(np.sum(~ok))}
    for name in ("pos_rms", "pos_rms_window", "att_rms_deg", "thrust_rms"):
        values = np.asarray(getattr(metrics, name))
        out[name] = float(np.mean(values[ok])) if ok.any() else float("nan")
    torque = np.linalg.norm(np.asarray(metrics.torque_rms), axis=-1)
    out["torque_rms"] = float(np.mean(torque[ok])) if ok.any() else float("nan")
    return out


def tune(controller, config, base_gains, bounds, settings: Settings, reference, train: Batch,
         validation: Optional[Batch] = None, validation_config=None, out_dir=None, resume=False,
         progress: Optional[Callable] = None) -> dict:
    """Minimise the objective over ``train`` (module docstring); validate on ``validation``.

    Args:
        controller: Controller; config: SimConfig of the training runs (``log_every`` is set to 0).
        base_gains: the starting gains (and the values of every gain not tuned).
        bounds: tuple of Bound, the tuned gains.
        settings: Settings.
        reference: the trajectories.Reference flown by every sample.
        train, validation: Batch of samples; ``validation_config`` the SimConfig of validation runs
            (default: ``config``).
        out_dir: directory of ``checkpoint.npz`` (every ``settings.checkpoint_every`` iterations)
            and ``history.json``; None keeps nothing on disk.
        resume: continue from ``out_dir``'s checkpoint when there is one.
        progress: called as ``progress(record)`` after each iteration (a dict, see Returns).

    Returns:
        ``{"gains", "params", "history"}``: the final gains pytree, their unconstrained values and
        one record per iteration (``iteration``, ``loss``, ``grad_norm``, ``gains`` by name,
        ``seconds``; ``validation`` metric means where validated).
    """
    optimizer = make_optimizer(settings)  # checks the settings
    check_bounds(base_gains, bounds)
    objective = settings.objective
    quiet = dataclasses.replace(config, log_every=0)
    loss = make_loss(controller, quiet, base_gains, bounds, objective, reference)
    params = to_unconstrained(base_gains, bounds)
    value_and_grad = jax.jit(make_gradient(loss, params, settings.gradient))
    evaluate = None
    if validation is not None:
        val_config = dataclasses.replace(validation_config or config, log_every=0)
        evaluate = jax.jit(make_loss(controller, val_config, base_gains, bounds, objective, reference))
    opt_state = optimizer.init(params)
    start, history = 0, []
    if resume and out_dir is not None and _checkpoint_path(out_dir).exists():
        start, params, opt_state, history = _load(out_dir, params, opt_state)

    def gains_of(params):
        return {".".join(b.path): io.to_jsonable(_get(to_gains(params, base_gains, bounds), b.path)) for b in bounds}

    @jax.jit
    def apply(grads, opt_state, params):
        # optax's Adam bias correction raises a Python float to an int32 count, which strict
        # dtype promotion refuses; the promotion it needs is the standard one.
        with jax.numpy_dtype_promotion("standard"):
            updates, opt_state = optimizer.update(grads, opt_state, params)
            return optax.apply_updates(params, updates), opt_state

    tic = time.perf_counter()
    for iteration in range(start, settings.iterations):
        (value, _), grads = value_and_grad(params, train.plants, train.x0s)
        params, opt_state = apply(grads, opt_state, params)
        flat_grads = ravel_pytree(grads)[0]
        record = {"iteration": iteration + 1, "loss": float(value),
                  "grad_norm": float(jnp.sqrt(flat_grads @ flat_grads)),
                  "gains": gains_of(params), "seconds": time.perf_counter() - tic}
        last = iteration + 1 == settings.iterations
        if evaluate is not None and ((iteration + 1) % settings.validate_every == 0 or last):
            val_value, val_metrics = evaluate(params, validation.plants, validation.x0s)
            record["validation"] = {"loss": float(val_value), **_mean_metrics(val_metrics)}
        history.append(record)
        if out_dir is not None and ((iteration + 1) % settings.checkpoint_every == 0 or last):
            _save(out_dir, iteration + 1, params, opt_state, history)
        if progress is not None:
            progress(record)
    if out_dir is not None:
        io.write_json(Path(out_dir) / "history.json", history)
    return {"gains": to_gains(params, base_gains, bounds), "params": params, "history": history}
