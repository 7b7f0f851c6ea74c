"""The time loop of a rollout: one ``lax.scan`` over steps, each a ``closed_loop.control_step``, with
the per-step record, the metrics sample and the divergence check.

A step is one control period (= dt in continuous mode). Values are logged at the start of each
step. The quaternion is renormalised after each step.

Clock: step k starts at t = k·step. A float64 run hands its fields that time. Below float64, t
near 100 s has a resolution of 8 µs, and the reference's phase Ω t rounds at that resolution afresh
in every step: a jitter that the attitude loop's switching term turns into chattering. There the
fields run on a clock that restarts every ``EPOCH_SECONDS``, the reference rebased to the epoch's
start (``trajectories.rebased``) and the plant at epoch + τ, so the time the controller sees is
τ = (k − k_epoch)·step, small and accurate, and its phase rounds only once per epoch.

Divergence: a sample whose next state is non-finite, or whose logged values leave the bounds of
``SimConfig`` (position error, speed, body rate), is flagged with the time of that step. From then
on its state is frozen, its integrator is fed the initial state (so no NaN can arise, not even in
a gradient), its metrics stop accumulating and its logged values are NaN.
"""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad import trajectories
from jaxquad.math import quaternion as quat
from jaxquad.math.quaternion import Quaternion
from jaxquad.math.vector import Vector3, norm, where
from jaxquad.plant import sensors
from jaxquad.plant.dynamics import PlantState
from jaxquad.sim import metrics as metrics_lib
from jaxquad.sim.closed_loop import ClosedLoop, LoopState, Plant, control_step, initial_state
from jaxquad.sim.config import SimConfig

__all__ = ["EPOCH_SECONDS", "STORED_CARRIES_BYTES", "Chunked", "Result", "Trajectory", "chunked", "clock", "rollout"]

EPOCH_SECONDS = 1.0  # below float64, the fields' clock restarts at every multiple of this (module docstring)
# per sample, what reverse mode may keep of the carries of all steps (``_scan``): the paper study's
# 3000 steps of 225 B fit; 100 s at 10 ms (2.25 MB) do not
STORED_CARRIES_BYTES = 2**20


class Trajectory(NamedTuple):
    """Logged values, leading axis time (R records); frames and units as in their sources.

    t (R,) [s]; pos, vel (R, 3) {I}; quat (R, 4); omega (R, 3) {B}; pos_des (R, 3); quat_des (R, 4);
    omega_des (R, 3); thrust (R,) [N]; torque (R, 3) [N m] (applied: after the limits, or those of the
    rotor speeds); estimates: the controller's state, its adaptive estimates (the law's NamedTuple,
    each Vector3 as (R, 3), each scalar as (R,), e.g. the cascade's ``psi_hat`` [1/s], ``Lambda_hat`` [N m]
    and ``mass_hat`` [kg]); surface
    (R, 3) [rad/s] (``Diagnostics.surface``); att_err (R,) [rad]; guard (R,) flag; saturated (R,) flag
    (a thrust, torque or rotor-speed limit acted); rotor_speed (R, 4) [rad/s] (zeros without a rotor
    model). Inside the scan a record holds the component form (Vector3, Quaternion); ``rollout``
    stacks the components once, after the scan.
    """

    t: jnp.ndarray
    pos: jnp.ndarray | Vector3
    vel: jnp.ndarray | Vector3
    quat: jnp.ndarray | Quaternion
    omega: jnp.ndarray | Vector3
    pos_des: jnp.ndarray | Vector3
    quat_des: jnp.ndarray | Quaternion
    omega_des: jnp.ndarray | Vector3
    thrust: jnp.ndarray
    torque: jnp.ndarray | Vector3
    estimates: tuple
    surface: jnp.ndarray | Vector3
    att_err: jnp.ndarray
    guard: jnp.ndarray
    saturated: jnp.ndarray
    rotor_speed: jnp.ndarray | tuple


class Result(NamedTuple):
    """``trajectory`` (Trajectory or None when nothing is logged) and ``metrics`` (Metrics)."""

    trajectory: Trajectory | None
    metrics: metrics_lib.Metrics


class _Carry(NamedTuple):
    y: LoopState
    acc: metrics_lib.Accumulator
    diverged: jnp.ndarray
    diverge_time: jnp.ndarray


def _all_finite(tree):
    """True when every element of every leaf is finite: one sum, which any NaN or inf poisons."""
    return jnp.isfinite(sum(jnp.sum(x) for x in jax.tree.leaves(tree)))


def _divisor_at_most(n: int, limit: int) -> int:
    """The largest divisor of ``n`` that is at most ``limit``."""
    return max(d for d in range(1, min(n, limit) + 1) if n % d == 0)


def _renormalize(y: LoopState) -> LoopState:
    return y._replace(plant=y.plant._replace(quat=quat.normalize(y.plant.quat)))


def _estimates(c, dtype):
    """The controller's state ``c`` (its adaptive estimates, a NamedTuple), in the run's dtype."""
    return jax.tree.map(lambda a: jnp.asarray(a, dtype), c)


def _diverging(config: SimConfig, y_next: LoopState, pos_err):
    """() bool: ``y_next`` is not finite or a divergence bound of ``config`` is exceeded."""
    x_next = y_next.plant
    bad = jnp.logical_not(_all_finite(y_next))  # a non-finite command or rate reaches y_next
    bad = bad | (norm(pos_err) > config.max_position_error)
    return bad | (norm(x_next.vel) > config.max_speed) | (norm(x_next.omega) > config.max_rate)


def _record(k, t, y: LoopState, actuation, diag, rotors):
    """The metrics Sample and the Trajectory record (component form) of step ``k`` at time ``t``;
    ``rotors`` the plant's Rotors (None without a rotor model)."""
    x, c = y.plant, y.controller
    dtype = t.dtype
    command, saturated = actuation
    pos_err = x.pos - diag.pos_des  # the true tracking errors
    att_err = quat.angle(quat.multiply(quat.conjugate(diag.quat_des), x.quat))
    speed, rate = norm(x.vel), norm(x.omega)
    ratio = None if rotors is None else metrics_lib.rotor_ratio(x.rotor_speed, rotors.speed_min, rotors.speed_max)
    sample = metrics_lib.Sample(
        k, pos_err, att_err, command.thrust, command.torque, diag.surface, diag.guard, speed, rate, saturated, ratio
    )
    rotor_speed = tuple(jnp.zeros(4, dtype) if x.rotor_speed is None else x.rotor_speed)
    record = Trajectory(
        t,
        x.pos,
        x.vel,
        x.quat,
        x.omega,
        diag.pos_des,
        diag.quat_des,
        diag.omega_des,
        command.thrust,
        command.torque,
        _estimates(c, dtype),
        diag.surface,
        att_err,
        diag.guard,
        saturated,
        rotor_speed,
    )
    return sample, record


def clock(loop: ClosedLoop, k, dtype):
    """``(loop, τ)``: the ClosedLoop on the clock of step ``k`` (an int32 index) and the step's start τ [s]
    on it: the run's own in float64, else one restarted at the step's epoch (module docstring). What
    the rollout hands ``closed_loop.control_step``; an analysis that evaluates the controller along a
    trajectory uses it to see the times the rollout's controller saw."""
    step = loop.config.step
    if jnp.dtype(dtype) == jnp.float64:
        return loop, k.astype(dtype) * step
    per_epoch = max(1, round(EPOCH_SECONDS / step))
    index = k // per_epoch
    epoch = index.astype(dtype) * (per_epoch * step)  # exact where the epoch's length is (1 s)
    rebased = dataclasses.replace(loop, ref=trajectories.rebased(loop.ref, epoch), epoch=epoch)
    return rebased, (k - index * per_epoch).astype(dtype) * step


def _step(loop: ClosedLoop, metric: metrics_lib.Metric, y0: LoopState, carry: _Carry, k):
    """One step of the scan: ``(next carry, record (Trajectory, component form), valid () bool)``."""
    t = k.astype(y0.plant.pos.x.dtype) * loop.config.step
    y_in = where(carry.diverged, y0, carry.y)
    noise, periods = loop.plant.sensors, loop.config.attitude_steps
    errors_at = lambda j: None if noise is None else sensors.draw(noise, k * periods + j, t.dtype)
    on_clock, tau = clock(loop, k, t.dtype)
    y_next, (actuation, diag) = control_step(on_clock, errors_at, y_in, tau)
    y_next = _renormalize(y_next)
    sample, record = _record(k, t, y_in, actuation, diag, loop.plant.rotors)
    bad = _diverging(loop.config, y_next, sample.pos_err)
    valid = jnp.logical_not(carry.diverged)
    diverged = carry.diverged | bad
    carry = _Carry(
        y=where(diverged, carry.y, y_next),
        acc=metrics_lib.accumulate(metric, carry.acc, sample, loop.config.window, valid),
        diverged=diverged,
        diverge_time=jnp.where(valid & bad, t, carry.diverge_time),
    )
    return carry, record, valid


def _step_row(loop: ClosedLoop, metric: metrics_lib.Metric, y0: LoopState, carry: _Carry, k, seen=None):
    """``_step`` with its record as one row of leaves (one store per step), NaN after a divergence;
    the record's tree structure is appended to the list ``seen`` (where given) as the step is traced."""
    carry, record, valid = _step(loop, metric, y0, carry, k)
    if seen is not None:
        seen.append(jax.tree.structure(record))
    return carry, jnp.where(valid, jnp.stack(jax.tree.leaves(record), axis=-1), jnp.nan)


def _unlogged(step, carry, ks):
    """The steps ``ks`` (an int array), keeping no record."""
    return jax.lax.scan(lambda c, k: (step(c, k)[0], None), carry, ks)[0]


def _logged_block(step, block: int, carry, r):
    """Record ``r``: its first step logged, the following ``block − 1`` unlogged."""
    ks = r * block + jnp.arange(block)
    carry, row = step(carry, ks[0])
    return _unlogged(step, carry, ks[1:]), row


def _chunk(step, config: SimConfig, per_chunk: int, progress, carry, chunk):
    """Chunk ``chunk`` of ``per_chunk`` records; reports its first step index to ``progress``."""
    block = max(config.log_every, 1)
    if progress is not None:
        jax.debug.callback(progress, chunk * per_chunk * block)
    records = chunk * per_chunk + jnp.arange(per_chunk)
    if config.log_every > 0:
        return jax.lax.scan(functools.partial(_logged_block, step, block), carry, records)
    return _unlogged(step, carry, records), None


def _carry_bytes(carry) -> int:
    """Bytes of one sample's carry (the shapes seen inside a vmap are one sample's)."""
    return sum(leaf.size * leaf.dtype.itemsize for leaf in jax.tree.leaves(carry))


def _chunking(config: SimConfig) -> tuple[int, int]:
    """``(chunks, records per chunk)`` of a run: up to 100 equal chunks of its records."""
    n_records = config.n_steps // max(config.log_every, 1)
    n_chunks = _divisor_at_most(n_records, 100)
    return n_chunks, n_records // n_chunks


def _chunker(step, config: SimConfig, carry, progress) -> Callable:
    """``chunk(carry, index) -> (carry, rows (records per chunk, leaves) or None)``: one chunk of the run,
    checkpointed where reverse mode may not keep every step's carry (``_scan``)."""
    chunk: Callable = functools.partial(_chunk, step, config, _chunking(config)[1], progress)
    if config.n_steps * _carry_bytes(carry) > STORED_CARRIES_BYTES:
        chunk = jax.checkpoint(chunk)
    return chunk


def _scan(step, config: SimConfig, carry, progress):
    """The whole run: ``(final carry, rows (R, leaves) or None)``.

    Time is split into chunks (progress is reported once per chunk) of records (one logged step
    followed by ``log_every − 1`` unlogged ones); without logging a chunk is a plain scan.

    Reverse mode keeps the carry of every step (each step is recomputed once, from its carry, and
    its RK4 field once more, stage by stage, in the transposed stage loop: ``integrators.rk4_step``)
    while they take at most ``STORED_CARRIES_BYTES`` per sample; beyond that it keeps one carry per
    chunk and recomputes each chunk's steps first, which costs one more forward pass.
    """
    n_chunks, _ = _chunking(config)
    carry, rows = jax.lax.scan(_chunker(step, config, carry, progress), carry, jnp.arange(n_chunks))
    return carry, None if rows is None else rows.reshape((-1, rows.shape[-1]))


def _trajectory(rows, structure) -> Trajectory:
    """The Trajectory of the rows (R, leaves) of records of tree structure ``structure``: every Vector3
    and Quaternion, and the rotor speeds' tuple, stacked on a last axis."""
    record = metrics_lib.stacked(jax.tree.unflatten(structure, [rows[:, i] for i in range(rows.shape[1])]))
    return record._replace(rotor_speed=jnp.stack(record.rotor_speed, axis=-1))


def rollout(
    controller,
    config: SimConfig,
    gains,
    plant: Plant,
    ref,
    x0: PlantState,
    progress: Callable | None = None,
    metric: metrics_lib.Metric = metrics_lib.SHIPPED,
) -> Result:
    """Simulate one sample of the closed loop (module docstring); pure and jit/vmap/grad-able.

    Args:
        controller: Controller(init, step).
        config: SimConfig (static).
        gains: the controller's gains pytree.
        plant: Plant, the truth.
        ref: the reference pytree (trajectories.Reference).
        x0: PlantState at t = 0 (component form).
        progress: optional host function ``progress(step_index)``, called at the start of each of
            (up to) 100 equal chunks of the run: a host callback, which keeps the program out of JAX's
            persistent compilation cache (``chunked`` reports the same steps from Python instead).
        metric: the metrics accumulated (static): a ``metrics.Metric``, by default ``metrics.SHIPPED``.

    Returns:
        Result(trajectory, metrics): ``metrics`` a ``metrics.Metrics``, or ``metrics.scores_type(metric)``.
    """
    loop = ClosedLoop(controller, config, gains, plant, ref)
    carry0 = _initial(loop, metric, x0)
    carry, rows = _scan(_stepper(loop, metric, carry0.y), config, carry0, progress)
    return _result(loop, metric, carry0.y, carry, rows)


def _initial(loop: ClosedLoop, metric: metrics_lib.Metric, x0: PlantState) -> _Carry:
    """The carry at t = 0: the loop's initial state (``closed_loop.initial_state``), no metrics yet."""
    dtype = x0.pos.x.dtype
    y0 = initial_state(loop, x0)
    return _Carry(y0, metrics_lib.init(metric, dtype), jnp.asarray(False), jnp.asarray(jnp.nan, dtype))


def _stepper(loop: ClosedLoop, metric: metrics_lib.Metric, y0: LoopState, seen=None) -> Callable:
    """``step(carry, k) -> (carry, row)`` of the scan (``_step_row``, ``seen`` its list of structures);
    reverse mode stores only the carry per step and recomputes the rest."""
    return jax.checkpoint(functools.partial(_step_row, loop, metric, y0, seen=seen))


def _result(loop: ClosedLoop, metric: metrics_lib.Metric, y0: LoopState, carry: _Carry, rows, structure=None) -> Result:
    """The Result of the final ``carry`` and the ``rows`` (R, leaves) of the records (None: none) of
    tree ``structure`` (None: from an abstract evaluation of one step)."""
    trajectory = None
    if rows is not None:
        if structure is None:
            structure = jax.tree.structure(jax.eval_shape(lambda: _step(loop, metric, y0, carry, jnp.int32(0))[1]))
        trajectory = _trajectory(rows, structure)
    final_estimates = _estimates(carry.y.controller, y0.plant.pos.x.dtype)
    metrics = metrics_lib.finalize(
        metric, carry.acc, loop.config.window, final_estimates, carry.diverged, carry.diverge_time
    )
    return Result(trajectory=trajectory, metrics=metrics)


def _start_program(controller, config: SimConfig, metric, gains, plant: Plant, ref, x0: PlantState) -> _Carry:
    return _initial(ClosedLoop(controller, config, gains, plant, ref), metric, x0)


def _advance_program(
    controller, config: SimConfig, metric, seen, gains, plant: Plant, ref, y0: LoopState, carry, index
):
    loop = ClosedLoop(controller, config, gains, plant, ref)
    return _chunker(_stepper(loop, metric, y0, seen), config, carry, None)(carry, index)


def _finish_program(controller, config: SimConfig, metric, structure, gains, plant: Plant, ref, y0, carry, rows):
    loop = ClosedLoop(controller, config, gains, plant, ref)
    return _result(loop, metric, y0, carry, None if rows is None else jnp.concatenate(rows), structure)


class Chunked(NamedTuple):
    """``rollout`` as three programs that Python calls in turn, advancing the scan chunk by chunk:
    ``start(gains, plant, ref, x0) -> carry``, ``advance(gains, plant, ref, y0, carry, index) -> (carry,
    rows (records per chunk, leaves) or None)`` once per chunk, and ``finish(gains, plant, ref, y0, carry,
    rows of every chunk) -> Result``; each a ``jax.stages.Lowered`` (``chunked``) or, after ``compile``,
    a ``jax.stages.Compiled``.

    Calling it reports progress from Python between two chunks, so that no program holds a host
    callback: JAX keeps no program with a host callback in its persistent compilation cache, while
    these three are kept and a second process loads them instead of compiling. The chunks and the
    steps are those of ``rollout`` (its progress reports the same step indices); the program boundaries
    let XLA compile the arithmetic differently, so the result equals ``rollout``'s to round-off.
    """

    start: Any
    advance: Any
    finish: Any
    chunks: int
    steps_per_chunk: int

    def compile(self) -> Chunked:
        """The three programs compiled (or loaded from the persistent compilation cache)."""
        return self._replace(start=self.start.compile(), advance=self.advance.compile(), finish=self.finish.compile())

    def __call__(self, gains, plant: Plant, ref, x0: PlantState, progress: Callable | None = None) -> Result:
        """The rollout's Result; ``progress(step_index)`` is called once the chunk before is done, before
        each chunk starts, with the chunk's first step index (as ``rollout`` reports it)."""
        carry = self.start(gains, plant, ref, x0)
        y0, rows = carry.y, []
        for index in range(self.chunks):
            if progress is not None:
                jax.block_until_ready(carry)
                progress(index * self.steps_per_chunk)
            carry, chunk_rows = self.advance(gains, plant, ref, y0, carry, _index(index))
            rows.append(chunk_rows)
        return self.finish(gains, plant, ref, y0, carry, None if rows[0] is None else tuple(rows))


def _index(index: int):
    """A chunk's index as ``rollout``'s scan hands it to a chunk (``jnp.arange``'s integer type)."""
    return np.asarray(index, jax.dtypes.canonicalize_dtype(jnp.int_))


def chunked(
    controller,
    config: SimConfig,
    gains,
    plant: Plant,
    ref,
    x0: PlantState,
    metric: metrics_lib.Metric = metrics_lib.SHIPPED,
) -> Chunked:
    """The programs of ``rollout(controller, config, gains, plant, ref, x0, metric=metric)`` run chunk by
    chunk (``Chunked``), lowered for these arguments (arrays or ``jax.ShapeDtypeStruct``)."""
    static = (controller, config, metric)
    start = jax.jit(functools.partial(_start_program, *static)).lower(gains, plant, ref, x0)
    carry = start.out_info
    index = jax.ShapeDtypeStruct((), _index(0).dtype)
    seen: list = []  # the record's structure, seen as advance is traced: finish need not trace a step again
    advancing = jax.jit(functools.partial(_advance_program, *static, seen))
    advance = advancing.lower(gains, plant, ref, carry.y, carry, index)
    n_chunks, per_chunk = _chunking(config)
    rows = advance.out_info[1]
    finish = jax.jit(functools.partial(_finish_program, *static, seen[0] if seen else None)).lower(
        gains, plant, ref, carry.y, carry, None if rows is None else (rows,) * n_chunks
    )
    return Chunked(start, advance, finish, n_chunks, per_chunk * max(config.log_every, 1))
