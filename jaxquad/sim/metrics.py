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
* rotor-speed margin over the whole run: each rotor's ratio ``r_i = |2ω_i − (ω_max + ω_min)| / (ω_max −
  ω_min)`` (``rotor_ratio``: 0 midway between the speed limits, 1 at either), its peak and its power
  mean of order 8, ``(mean_{k,i} r_{k,i}⁸)^{1/8}`` (0 without a rotor model).
* the controller's final state, its adaptive estimates (``estimates_final``: the law's own
  NamedTuple, each Vector3 as a (3,) array).
* steps after a divergence are not counted.

Composition, in the manner of optax's ``GradientTransformation`` and ``chain``: a ``Metric`` (one
metric or a family that shares sums) is ``(init, update, finalize, scores)``, pure functions of its own
state; ``scores`` is the NamedTuple that ``finalize`` returns, each field ``Annotated`` with its unit.
``chain(*metrics)`` is one ``Metric`` whose state is the tuple of their states and whose scores are
all of their fields, in order. The rollout carries an ``Accumulator`` (the step ``Counts`` that every
mean divides by, and the state) and derives each step's ``Weights`` once for every metric. ``SHIPPED``
is the chain that every rollout runs; ``Metrics`` is generated from it (its scores, then ``Outcome``).
Adding a metric is one ``Metric`` and one entry of ``SHIPPED``.

``named_arrays`` flattens a Metrics (or a Trajectory) into named arrays for tables and files:
nested fields get dotted names, e.g. ``estimates_final.psi_hat``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, Any, NamedTuple, get_type_hints

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad.math.quaternion import Quaternion
from jaxquad.math.smooth import safe_sqrt
from jaxquad.math.vector import Vector3, norm

__all__ = [
    "SHIPPED",
    "Accumulator",
    "Counts",
    "Metric",
    "Metrics",
    "MetricsWindow",
    "Outcome",
    "Sample",
    "Weights",
    "accumulate",
    "attitude",
    "chain",
    "chattering",
    "finalize",
    "guard",
    "init",
    "named_arrays",
    "peaks",
    "position",
    "rotor",
    "rotor_ratio",
    "saturation",
    "scalar_fields",
    "scores_type",
    "stacked",
    "thrust",
    "torque",
    "units",
]


@dataclass(frozen=True)
class MetricsWindow:
    """Static step indices: ``n_steps`` in the run, ``window_start`` and ``settle_start``; ``step`` h [s]."""

    n_steps: int
    window_start: int
    settle_start: int
    step: float

    @property
    def seconds(self) -> float:
        """The window's length [s]: ``(n_steps − window_start)·h``."""
        return (self.n_steps - self.window_start) * self.step


class Sample(NamedTuple):
    """Values logged at the start of step ``step`` (its index k): p̃ (Vector3) [m], attitude error () [rad],
    thrust () [N], torque (Vector3) [N m], the sliding variable ``surface`` (Vector3) [rad/s], guard
    flag (), speed ‖v‖ () [m/s], body rate ‖ω‖ () [rad/s], saturation flag () (a thrust, torque or
    rotor-speed limit acted) and the rotor speeds' ratios to their limits (4,) [-] (``rotor_ratio``;
    None without a rotor model)."""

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
    rotor_ratio: jnp.ndarray | None


class Weights(NamedTuple):
    """How one step counts, each (): ``valid`` bool (False after a divergence); ``use`` 1 while valid;
    ``window`` 1 for a valid step in the window; ``pair`` 1 when k − 1 and k both are; ``settled`` bool,
    a valid step with k ≥ settle_start. ``use``, ``window``, ``pair`` in the run's dtype."""

    valid: jnp.ndarray
    use: jnp.ndarray
    window: jnp.ndarray
    pair: jnp.ndarray
    settled: jnp.ndarray


class Counts(NamedTuple):
    """Steps counted (each () in the run's dtype): over the whole run and in the window."""

    all: jnp.ndarray
    window: jnp.ndarray


class Metric(NamedTuple):
    """One metric or family: ``init(dtype) -> state``; ``update(state, sample, weights) -> state``;
    ``finalize(state, counts, window) -> scores`` (a ``scores`` NamedTuple, each field ``Annotated`` with
    its unit)."""

    init: Callable[[Any], Any]
    update: Callable[[Any, Sample, Weights], Any]
    finalize: Callable[[Any, Counts, MetricsWindow], Any]
    scores: type


class Outcome(NamedTuple):
    """What the rollout adds to the scores: the controller's final state (the law's NamedTuple, its
    fields annotated there), whether and when [s] the run diverged."""

    estimates_final: tuple
    diverged: Annotated[jnp.ndarray, "-"]
    diverge_time: Annotated[jnp.ndarray, "s"]


def _zeros(dtype, *shapes: str):
    """A zero () for each "s" of ``shapes``, a zero Vector3 for each "v"."""
    zero = jnp.zeros((), dtype)
    return tuple(Vector3(zero, zero, zero) if s == "v" else zero for s in shapes)


def _keep(weights: Weights, new, old):
    """``new`` while the step is valid, else ``old`` (leaf by leaf)."""
    return jax.tree.map(lambda a, b: jnp.where(weights.valid, a, b), new, old)


def _maximum(a, b):
    return jax.tree.map(jnp.maximum, a, b)


def _magnitude(v: Vector3) -> Vector3:
    return v.map(jnp.abs)


def _total(v: Vector3):
    return v.x + v.y + v.z


def _rms(total, count):
    return safe_sqrt(total / jnp.maximum(count, 1.0))


def _fraction(count, counts: Counts):
    return count / jnp.maximum(counts.all, 1.0)


_DEGREES = 180.0 / jnp.pi


# position: sums of p̃² over the run and the window, the largest ‖p̃‖ once settled
class PositionScores(NamedTuple):
    pos_rms: Annotated[jnp.ndarray, "m"]
    pos_rms_axis: Annotated[jnp.ndarray, "m"]
    pos_rms_window: Annotated[jnp.ndarray, "m"]
    pos_rms_window_axis: Annotated[jnp.ndarray, "m"]
    pos_err_max_settled: Annotated[jnp.ndarray, "m"]


def _position_update(state, sample: Sample, w: Weights):
    sq_all, sq_window, max_settled = state
    sq = sample.pos_err * sample.pos_err
    return (
        sq_all + w.use * sq,
        sq_window + w.window * sq,
        jnp.where(w.settled, jnp.maximum(max_settled, norm(sample.pos_err)), max_settled),
    )


def _position_finalize(state, counts: Counts, window: MetricsWindow) -> PositionScores:
    sq_all, sq_window, max_settled = state
    return PositionScores(
        pos_rms=_rms(_total(sq_all), counts.all),
        pos_rms_axis=_rms(sq_all.stack(), counts.all),
        pos_rms_window=_rms(_total(sq_window), counts.window),
        pos_rms_window_axis=_rms(sq_window.stack(), counts.window),
        # No step after settle_time (a run shorter than it): the metric has no value.
        pos_err_max_settled=max_settled
        if window.settle_start < window.n_steps
        else jnp.full_like(max_settled, jnp.nan),
    )


position = Metric(lambda dtype: _zeros(dtype, "v", "v", "s"), _position_update, _position_finalize, PositionScores)


# attitude: sums of the error angle² and its maxima, over the run and the window
class AttitudeScores(NamedTuple):
    att_rms_deg: Annotated[jnp.ndarray, "deg"]
    att_rms_window_deg: Annotated[jnp.ndarray, "deg"]
    att_max_deg: Annotated[jnp.ndarray, "deg"]
    att_max_window_deg: Annotated[jnp.ndarray, "deg"]


def _attitude_update(state, sample: Sample, w: Weights):
    sq_all, sq_window, max_all, max_window = state
    sq = sample.att_err * sample.att_err
    return (
        sq_all + w.use * sq,
        sq_window + w.window * sq,
        _keep(w, jnp.maximum(max_all, sample.att_err), max_all),
        jnp.where(w.window > 0, jnp.maximum(max_window, sample.att_err), max_window),
    )


def _attitude_finalize(state, counts: Counts, window: MetricsWindow) -> AttitudeScores:
    sq_all, sq_window, max_all, max_window = state
    return AttitudeScores(
        att_rms_deg=_DEGREES * _rms(sq_all, counts.all),
        att_rms_window_deg=_DEGREES * _rms(sq_window, counts.window),
        att_max_deg=_DEGREES * max_all,
        att_max_window_deg=_DEGREES * max_window,
    )


attitude = Metric(lambda dtype: _zeros(dtype, "s", "s", "s", "s"), _attitude_update, _attitude_finalize, AttitudeScores)


# thrust: its peak |T| and RMS over the run
class ThrustScores(NamedTuple):
    thrust_peak: Annotated[jnp.ndarray, "N"]
    thrust_rms: Annotated[jnp.ndarray, "N"]


def _thrust_update(state, sample: Sample, w: Weights):
    peak, sq = state
    return _keep(w, jnp.maximum(peak, jnp.abs(sample.thrust)), peak), sq + w.use * sample.thrust * sample.thrust


thrust = Metric(
    lambda dtype: _zeros(dtype, "s", "s"),
    _thrust_update,
    lambda state, counts, window: ThrustScores(state[0], _rms(state[1], counts.all)),
    ThrustScores,
)


# torque: per-axis peak |τ_i| and RMS over the run
class TorqueScores(NamedTuple):
    torque_peak: Annotated[jnp.ndarray, "N m"]
    torque_rms: Annotated[jnp.ndarray, "N m"]


def _torque_update(state, sample: Sample, w: Weights):
    peak, sq = state
    return _keep(w, _maximum(peak, _magnitude(sample.torque)), peak), sq + w.use * sample.torque * sample.torque


torque = Metric(
    lambda dtype: _zeros(dtype, "v", "v"),
    _torque_update,
    lambda state, counts, window: TorqueScores(state[0].stack(), _rms(state[1].stack(), counts.all)),
    TorqueScores,
)


# chattering over the window: Σ|τ_k − τ_{k−1}| and sign flips of the sliding variable, per second
class ChatteringScores(NamedTuple):
    torque_variation_rate: Annotated[jnp.ndarray, "N m/s"]
    surface_flip_rate: Annotated[jnp.ndarray, "1/s"]


def _chattering_update(state, sample: Sample, w: Weights):
    variation, flips, prev_torque, prev_surface = state
    dtype = flips.dtype
    flipped = sum((s * prev < 0.0).astype(dtype) for s, prev in zip(sample.surface, prev_surface))
    return (
        variation + w.pair * _magnitude(sample.torque - prev_torque),
        flips + w.pair * flipped,
        _keep(w, sample.torque, prev_torque),
        _keep(w, sample.surface, prev_surface),
    )


chattering = Metric(
    lambda dtype: _zeros(dtype, "v", "s", "v", "v"),
    _chattering_update,
    lambda state, counts, window: ChatteringScores(state[0].stack() / window.seconds, state[1] / window.seconds),
    ChatteringScores,
)


def _fraction_of_steps(flag: str, scores) -> Metric:
    """The fraction of the run's steps at which the () flag ``Sample.<flag>`` was set, as the one field
    of ``scores``."""
    return Metric(
        lambda dtype: _zeros(dtype, "s"),
        lambda state, sample, w: (state[0] + w.use * getattr(sample, flag),),
        lambda state, counts, window: scores(_fraction(state[0], counts)),
        scores,
    )


# the fraction of steps at which the law's guard acted
class GuardScores(NamedTuple):
    guard_fraction: Annotated[jnp.ndarray, "-"]


guard = _fraction_of_steps("guard", GuardScores)


# peaks of ‖v‖ and ‖ω‖ over the run (what the divergence bounds test)
class PeakScores(NamedTuple):
    speed_peak: Annotated[jnp.ndarray, "m/s"]
    rate_peak: Annotated[jnp.ndarray, "rad/s"]


peaks = Metric(
    lambda dtype: _zeros(dtype, "s", "s"),
    lambda state, sample, w: _keep(w, _maximum(state, (sample.speed, sample.rate)), state),
    lambda state, counts, window: PeakScores(*state),
    PeakScores,
)


# the fraction of steps at which an actuator limit acted
class SaturationScores(NamedTuple):
    saturation_fraction: Annotated[jnp.ndarray, "-"]


saturation = _fraction_of_steps("saturated", SaturationScores)


def rotor_ratio(speeds, speed_min, speed_max):
    """How close each rotor speed is to its limits: ``r_i = |2ω_i − (ω_max + ω_min)| / (ω_max − ω_min)``
    [-], 0 midway between them, 1 at either; ``speeds`` ω (4,) [rad/s], the limits () [rad/s]; (4,)."""
    return jnp.abs(2.0 * speeds - (speed_max + speed_min)) / (speed_max - speed_min)


# the rotor-speed margin over the run: the peak of max_i r_i and the power mean (mean_{k,i} r_{k,i}⁸)^{1/8}
class RotorScores(NamedTuple):
    """``rotor_ratio_peak``: max over the run's steps k and rotors i of ``r_{k,i}`` (``rotor_ratio``);
    ``rotor_ratio_pmean``: their power mean of order 8, ``(Σ_k Σ_i r_{k,i}⁸ / (4 N))^{1/8}`` over the N
    steps counted, which lies between their RMS and their peak and, unlike the peak, has a gradient
    from every step (weighted by ``r⁷``, so the steps nearest a limit dominate). Both 0 without a rotor
    model."""

    rotor_ratio_peak: Annotated[jnp.ndarray, "-"]
    rotor_ratio_pmean: Annotated[jnp.ndarray, "-"]


def _rotor_update(state, sample: Sample, w: Weights):
    if sample.rotor_ratio is None:  # no rotor model: nothing to add, and nothing added to the program
        return state
    peak, total = state
    r = sample.rotor_ratio
    square = r * r
    return _keep(w, jnp.maximum(peak, jnp.max(r)), peak), total + w.use * jnp.sum(square * square * square * square)


def _rotor_finalize(state, counts: Counts, window: MetricsWindow) -> RotorScores:
    peak, total = state
    mean = total / (4.0 * jnp.maximum(counts.all, 1.0))
    return RotorScores(peak, safe_sqrt(safe_sqrt(safe_sqrt(mean))))  # the 8th root; derivative 0 at 0


rotor = Metric(lambda dtype: _zeros(dtype, "s", "s"), _rotor_update, _rotor_finalize, RotorScores)


def _fields(types) -> list:
    """``(name, Annotated type)`` of every field of the NamedTuple types ``types``, in order."""
    return [item for t in types for item in get_type_hints(t, include_extras=True).items()]


def chain(*metrics: Metric) -> Metric:
    """One Metric of ``metrics``: its state the tuple of theirs, its scores all of their fields in order."""
    scores = NamedTuple("Scores", _fields(m.scores for m in metrics))  # type: ignore[misc]
    return Metric(
        init=lambda dtype: tuple(m.init(dtype) for m in metrics),
        update=lambda states, sample, w: tuple(m.update(s, sample, w) for m, s in zip(metrics, states)),
        finalize=lambda states, counts, window: scores(
            *(v for m, s in zip(metrics, states) for v in m.finalize(s, counts, window))
        ),
        scores=scores,
    )


SHIPPED = chain(position, attitude, thrust, torque, chattering, guard, peaks, saturation, rotor)


class Accumulator(NamedTuple):
    """What a rollout carries for a Metric: the step Counts and the Metric's state."""

    counts: Counts
    state: Any


def init(metric: Metric, dtype) -> Accumulator:
    """Zero counts and ``metric``'s initial state, in the float dtype ``dtype``."""
    zero = jnp.zeros((), dtype)
    return Accumulator(Counts(zero, zero), metric.init(dtype))


def accumulate(metric: Metric, acc: Accumulator, sample: Sample, window: MetricsWindow, valid) -> Accumulator:
    """Add one step's sample; ``valid`` () bool is False after a divergence (nothing is added)."""
    dtype = acc.counts.all.dtype
    use = valid.astype(dtype)
    w = Weights(
        valid=valid,
        use=use,
        window=(sample.step >= window.window_start).astype(dtype) * use,
        pair=(sample.step > window.window_start).astype(dtype) * use,  # both k−1 and k in the window
        settled=jnp.logical_and(sample.step >= window.settle_start, valid),
    )
    counts = Counts(acc.counts.all + w.use, acc.counts.window + w.window)
    return Accumulator(counts, metric.update(acc.state, sample, w))


@functools.cache
def scores_type(metric: Metric) -> Any:
    """The NamedTuple a rollout that runs ``metric`` (a chain) gives: its scores, then ``Outcome``'s."""
    return NamedTuple("Metrics", _fields((metric.scores, Outcome)))


if TYPE_CHECKING:
    Metrics = Any
else:
    Metrics = scores_type(SHIPPED)
    Metrics.__doc__ = """Scores of one rollout (``SHIPPED``'s, then ``Outcome``); per-axis ones are (3,)
    arrays; ``estimates_final`` the controller's final state (its own NamedTuple of (3,) arrays). See the
    module docstring. Each field's type is ``Annotated`` with its unit ("-": none; ``units``)."""


def finalize(metric: Metric, acc: Accumulator, window: MetricsWindow, estimates, diverged, diverge_time):
    """The ``scores_type(metric)`` of a run: ``metric``'s scores and the Outcome; ``estimates`` is the
    controller's final state (a NamedTuple of Vector3s)."""
    scores = metric.finalize(acc.state, acc.counts, window)
    return scores_type(metric)(*scores, stacked(estimates), diverged, diverge_time)


def stacked(tree):
    """``tree`` with every Vector3 and Quaternion as one array, its components on a last axis."""
    is_vector = lambda v: isinstance(v, (Vector3, Quaternion))
    return jax.tree.map(lambda v: v.stack() if is_vector(v) else v, tree, is_leaf=is_vector)


def scalar_fields() -> tuple:
    """The fields of ``Metrics`` that hold one number per run (shape ``()``) and score it: every
    field but the nested ``estimates_final`` and the outcome (``diverged``, ``diverge_time``)."""
    window = MetricsWindow(n_steps=2, window_start=1, settle_start=0, step=1.0)

    def scores():  # traced only (no array is made): importing the schema must not start JAX's backend
        acc = init(SHIPPED, jnp.float32)
        return SHIPPED.finalize(acc.state, acc.counts, window)

    shapes = jax.eval_shape(scores)
    return tuple(name for name, shape in shapes._asdict().items() if shape.shape == ())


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


def units(estimates=(), metric: Metric = SHIPPED) -> dict:
    """The unit of each array that ``named_arrays`` gives of the scores of a run of ``metric`` whose
    ``estimates_final`` is ``estimates`` (the law's state: ``Controller.init``'s NamedTuple, its Vector3s
    stacked or not), by the same names: ``{"pos_rms": "m", ..., "estimates_final.mass_hat": "kg", ...}``,
    "-" for none; each declared once, in the field's ``Annotated`` type (a Metric's scores, ``Outcome``,
    the law's state)."""
    kind = scores_type(metric)
    skeleton = kind._make([0.0] * len(kind._fields))._replace(estimates_final=stacked(estimates))
    unit = lambda owner, field: get_type_hints(owner, include_extras=True)[field].__metadata__[0]
    return {name: unit(owner, field) for name, _, owner, field in _named_fields(skeleton)}
