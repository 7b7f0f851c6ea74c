"""Closed-loop performance metrics, accumulated step by step inside the rollout's scan.

Every metric is a running sum, maximum or count over the values logged at the start of each
step, so a rollout needs no stored trajectory to score it (Monte Carlo and tuning runs keep only
these). With step index k, step length h and N steps:

* whole run: all k; evaluation window: the last ``window`` seconds, ``k ≥ N − window/h``
  (for the paper's scenario t_k ∈ [90, 100) s); settled: ``k ≥ settle_time/h``.
* position RMS ``√(mean ‖p̃_k‖²)``, per axis ``√(mean p̃_{k,i}²)``; attitude error
  ``2 arccos|q̃0|`` in degrees.
* chattering over the window: torque total variation per second ``Σ|τ_k − τ_{k−1}| / window``
  [N m/s] and sign flips of the law's sliding variable (``Diagnostics.surface``) per second
  (summed over the three axes) [1/s].
* peaks over the whole run: speed ‖v‖ [m/s] and body rate ‖ω‖ [rad/s] (what the divergence
  bounds test), thrust and per-axis torque; the fraction of steps at which an actuator limit acted
  (thrust or torque clip, or the rotor mixer's).
* the controller's final state, its adaptive estimates (``estimates_final``: the law's own
  NamedTuple, each Vector3 as a (3,) array).
* steps after a divergence are not counted.

``named_arrays`` flattens a Metrics (or a Trajectory) into named arrays for tables and files:
nested fields get dotted names, e.g. ``estimates_final.psi_hat``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, NamedTuple, get_type_hints

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad.math.quaternion import Quaternion
from jaxquad.math.smooth import safe_sqrt
from jaxquad.math.vector import Vector3, norm

__all__ = [
    "Accumulator",
    "Metrics",
    "MetricsWindow",
    "Sample",
    "accumulate",
    "finalize",
    "init_accumulator",
    "named_arrays",
    "scalar_fields",
    "stacked",
    "units",
]


@dataclass(frozen=True)
class MetricsWindow:
    """Static step indices: ``n_steps`` in the run, ``window_start`` and ``settle_start``; ``step`` h [s]."""

    n_steps: int
    window_start: int
    settle_start: int
    step: float


class Sample(NamedTuple):
    """Values logged at the start of step ``step`` (its index k): p̃ (Vector3) [m], attitude error () [rad],
    thrust () [N], torque (Vector3) [N m], the sliding variable ``surface`` (Vector3) [rad/s], guard
    flag (), speed ‖v‖ () [m/s], body rate ‖ω‖ () [rad/s] and saturation flag () (a thrust, torque or
    rotor-speed limit acted)."""

    step: jnp.ndarray
    pos_err: Vector3
    att_err: jnp.ndarray
    thrust: jnp.ndarray
    torque: Vector3
    surface: Vector3
    guard: jnp.ndarray
    speed: jnp.ndarray
    rate: jnp.ndarray
    saturated: jnp.ndarray


class Accumulator(NamedTuple):
    """Running sums (``sq_*``), maxima (``max_*``, ``*_peak``) and counts of the metrics; per-axis
    ones are Vector3s."""

    count_all: jnp.ndarray
    count_window: jnp.ndarray
    sq_pos_all: Vector3
    sq_pos_window: Vector3
    max_pos_settled: jnp.ndarray
    sq_att_all: jnp.ndarray
    sq_att_window: jnp.ndarray
    max_att_all: jnp.ndarray
    max_att_window: jnp.ndarray
    thrust_peak: jnp.ndarray
    sq_thrust: jnp.ndarray
    torque_peak: Vector3
    sq_torque: Vector3
    torque_variation: Vector3
    surface_flips: jnp.ndarray
    guard_count: jnp.ndarray
    prev_torque: Vector3
    prev_surface: Vector3
    speed_peak: jnp.ndarray
    rate_peak: jnp.ndarray
    saturation_count: jnp.ndarray


class Metrics(NamedTuple):
    """Scores of one rollout; per-axis ones are (3,) arrays; ``estimates_final`` the controller's final
    state (its own NamedTuple of (3,) arrays). See the module docstring.

    Each field's type is ``Annotated`` with its unit ("-": none; ``units``); ``estimates_final``'s fields
    are annotated in the law's state NamedTuple the same way."""

    pos_rms: Annotated[jnp.ndarray, "m"]
    pos_rms_axis: Annotated[jnp.ndarray, "m"]
    pos_rms_window: Annotated[jnp.ndarray, "m"]
    pos_rms_window_axis: Annotated[jnp.ndarray, "m"]
    pos_err_max_settled: Annotated[jnp.ndarray, "m"]
    att_rms_deg: Annotated[jnp.ndarray, "deg"]
    att_rms_window_deg: Annotated[jnp.ndarray, "deg"]
    att_max_deg: Annotated[jnp.ndarray, "deg"]
    att_max_window_deg: Annotated[jnp.ndarray, "deg"]
    thrust_peak: Annotated[jnp.ndarray, "N"]
    thrust_rms: Annotated[jnp.ndarray, "N"]
    torque_peak: Annotated[jnp.ndarray, "N m"]
    torque_rms: Annotated[jnp.ndarray, "N m"]
    torque_variation_rate: Annotated[jnp.ndarray, "N m/s"]
    surface_flip_rate: Annotated[jnp.ndarray, "1/s"]
    guard_fraction: Annotated[jnp.ndarray, "-"]
    speed_peak: Annotated[jnp.ndarray, "m/s"]
    rate_peak: Annotated[jnp.ndarray, "rad/s"]
    saturation_fraction: Annotated[jnp.ndarray, "-"]
    estimates_final: tuple
    diverged: Annotated[jnp.ndarray, "-"]
    diverge_time: Annotated[jnp.ndarray, "s"]


def init_accumulator(dtype) -> Accumulator:
    """All-zero accumulator of the given float dtype."""
    zero = jnp.zeros((), dtype)
    three = Vector3(zero, zero, zero)
    return Accumulator(
        zero,
        zero,
        three,
        three,
        zero,
        zero,
        zero,
        zero,
        zero,
        zero,
        zero,
        three,
        three,
        three,
        zero,
        zero,
        three,
        three,
        zero,
        zero,
        zero,
    )


def accumulate(acc: Accumulator, sample: Sample, window: MetricsWindow, valid) -> Accumulator:
    """Add one step's sample; ``valid`` () bool is False after a divergence (nothing is added)."""
    dtype = acc.count_all.dtype
    use = valid.astype(dtype)
    in_window = (sample.step >= window.window_start).astype(dtype) * use
    pair = (sample.step > window.window_start).astype(dtype) * use  # both k−1 and k in the window
    settled = jnp.logical_and(sample.step >= window.settle_start, valid)
    sq_pos = sample.pos_err * sample.pos_err
    sq_att = sample.att_err * sample.att_err
    flips = sum((s * prev < 0.0).astype(dtype) for s, prev in zip(sample.surface, acc.prev_surface))
    keep = lambda new, old: jax.tree.map(lambda a, b: jnp.where(valid, a, b), new, old)
    maximum = lambda a, b: jax.tree.map(jnp.maximum, a, b)
    magnitude = lambda v: v.map(jnp.abs)
    return Accumulator(
        count_all=acc.count_all + use,
        count_window=acc.count_window + in_window,
        sq_pos_all=acc.sq_pos_all + use * sq_pos,
        sq_pos_window=acc.sq_pos_window + in_window * sq_pos,
        max_pos_settled=jnp.where(settled, jnp.maximum(acc.max_pos_settled, norm(sample.pos_err)), acc.max_pos_settled),
        sq_att_all=acc.sq_att_all + use * sq_att,
        sq_att_window=acc.sq_att_window + in_window * sq_att,
        max_att_all=keep(jnp.maximum(acc.max_att_all, sample.att_err), acc.max_att_all),
        max_att_window=jnp.where(in_window > 0, jnp.maximum(acc.max_att_window, sample.att_err), acc.max_att_window),
        thrust_peak=keep(jnp.maximum(acc.thrust_peak, jnp.abs(sample.thrust)), acc.thrust_peak),
        sq_thrust=acc.sq_thrust + use * sample.thrust * sample.thrust,
        torque_peak=keep(maximum(acc.torque_peak, magnitude(sample.torque)), acc.torque_peak),
        sq_torque=acc.sq_torque + use * sample.torque * sample.torque,
        torque_variation=acc.torque_variation + pair * magnitude(sample.torque - acc.prev_torque),
        surface_flips=acc.surface_flips + pair * flips,
        guard_count=acc.guard_count + use * sample.guard,
        prev_torque=keep(sample.torque, acc.prev_torque),
        prev_surface=keep(sample.surface, acc.prev_surface),
        speed_peak=keep(jnp.maximum(acc.speed_peak, sample.speed), acc.speed_peak),
        rate_peak=keep(jnp.maximum(acc.rate_peak, sample.rate), acc.rate_peak),
        saturation_count=acc.saturation_count + use * sample.saturated,
    )


def _rms(total, count):
    return safe_sqrt(total / jnp.maximum(count, 1.0))


def stacked(tree):
    """``tree`` with every Vector3 and Quaternion as one array, its components on a last axis."""
    is_vector = lambda v: isinstance(v, (Vector3, Quaternion))
    return jax.tree.map(lambda v: v.stack() if is_vector(v) else v, tree, is_leaf=is_vector)


def scalar_fields() -> tuple:
    """The fields of ``Metrics`` that hold one number per run (shape ``()``) and score it: every
    field but the nested ``estimates_final`` and the outcome (``diverged``, ``diverge_time``)."""
    scalar = jax.ShapeDtypeStruct((), jnp.float32)
    window = MetricsWindow(n_steps=2, window_start=1, settle_start=0, step=1.0)
    shapes = jax.eval_shape(
        lambda diverged, time: finalize(init_accumulator(jnp.float32), window, (), diverged, time),
        jax.ShapeDtypeStruct((), jnp.bool_),
        scalar,
    )
    outcome = ("diverged", "diverge_time")
    return tuple(
        name for name, shape in shapes._asdict().items() if getattr(shape, "shape", None) == () and name not in outcome
    )


def _named_fields(record, prefix: str = ""):
    """``(dotted name, value, NamedTuple type, field)`` of each array field of a NamedTuple, nested
    NamedTuples flattened (``named_arrays``)."""
    for name, value in record._asdict().items():
        if hasattr(value, "_asdict"):
            yield from _named_fields(value, f"{prefix}{name}.")
        elif not (isinstance(value, tuple) and not value):  # () : a state without fields
            yield prefix + name, value, type(record), name


def named_arrays(record, prefix: str = "") -> dict:
    """The arrays of a NamedTuple (Metrics, Trajectory) by name, nested NamedTuples flattened into dotted
    names (``estimates_final.psi_hat``); an empty one gives no entry."""
    return {name: np.asarray(value) for name, value, _, _ in _named_fields(record, prefix)}


def units(estimates=()) -> dict:
    """The unit of each array that ``named_arrays`` gives of a Metrics whose ``estimates_final`` is
    ``estimates`` (the law's state: ``Controller.init``'s NamedTuple, its Vector3s stacked or not), by
    the same names: ``{"pos_rms": "m", ..., "estimates_final.mass_hat": "kg", ...}``, "-" for none; each
    declared once, in the field's ``Annotated`` type (``Metrics``, the law's state)."""
    skeleton = Metrics._make([0.0] * len(Metrics._fields))._replace(estimates_final=stacked(estimates))
    unit = lambda owner, field: get_type_hints(owner, include_extras=True)[field].__metadata__[0]
    return {name: unit(owner, field) for name, _, owner, field in _named_fields(skeleton)}


def finalize(acc: Accumulator, window: MetricsWindow, estimates, diverged, diverge_time) -> Metrics:
    """Turn the sums into metrics; ``estimates`` is the controller's final state (a NamedTuple of Vector3s)."""
    degrees = 180.0 / jnp.pi
    window_seconds = (window.n_steps - window.window_start) * window.step
    total = lambda v: v.x + v.y + v.z
    return Metrics(
        pos_rms=_rms(total(acc.sq_pos_all), acc.count_all),
        pos_rms_axis=_rms(acc.sq_pos_all.stack(), acc.count_all),
        pos_rms_window=_rms(total(acc.sq_pos_window), acc.count_window),
        pos_rms_window_axis=_rms(acc.sq_pos_window.stack(), acc.count_window),
        # No step after settle_time (a run shorter than it): the metric has no value.
        pos_err_max_settled=acc.max_pos_settled
        if window.settle_start < window.n_steps
        else jnp.full_like(acc.max_pos_settled, jnp.nan),
        att_rms_deg=degrees * _rms(acc.sq_att_all, acc.count_all),
        att_rms_window_deg=degrees * _rms(acc.sq_att_window, acc.count_window),
        att_max_deg=degrees * acc.max_att_all,
        att_max_window_deg=degrees * acc.max_att_window,
        thrust_peak=acc.thrust_peak,
        thrust_rms=_rms(acc.sq_thrust, acc.count_all),
        torque_peak=acc.torque_peak.stack(),
        torque_rms=_rms(acc.sq_torque.stack(), acc.count_all),
        torque_variation_rate=acc.torque_variation.stack() / window_seconds,
        surface_flip_rate=acc.surface_flips / window_seconds,
        guard_fraction=acc.guard_count / jnp.maximum(acc.count_all, 1.0),
        speed_peak=acc.speed_peak,
        rate_peak=acc.rate_peak,
        saturation_fraction=acc.saturation_count / jnp.maximum(acc.count_all, 1.0),
        estimates_final=stacked(estimates),
        diverged=diverged,
        diverge_time=diverge_time,
    )
