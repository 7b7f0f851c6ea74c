"""Closed-loop rollouts: one ``lax.scan`` over time, one ``vmap`` over samples.

Two loops, chosen by ``SimConfig.mode``:

* ``"continuous"`` (the paper's): plant and controller state form one ODE, integrated with the
  chosen method; the controller is evaluated at every stage.
* ``"sampled"``: the controller runs every ``control_substeps`` plant steps; its command is held
  (zero-order hold) over those sub-steps and its internal state advances by forward Euler over
  the control period. With ``delay_steps = n`` the command applied is the one computed n periods
  earlier (a transport delay; before t = 0 the vehicle flew the command of t = 0).

A vehicle with a rotor model (``Plant.rotors``) turns the command into rotor-speed commands by the
mixer (``rotors.mix``); the rotor speeds follow them with the motor time constant and give the
thrust and torque that act. Otherwise the command's thrust and torque act directly, clipped to the
vehicle's limits.

A step is one control period (= dt in continuous mode). Values are logged at the start of each
step. The quaternion is renormalised after each step.

Divergence: a sample whose next state is non-finite, or whose logged values leave the bounds of
``SimConfig`` (position error, speed, body rate), is flagged with the time of that step. From then
on its state is frozen, its integrator is fed the initial state (so no NaN can arise, not even in
a gradient), its metrics stop accumulating and its logged values are NaN.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxquad.math import quaternion as quat
from jaxquad.math.vector import Vector3, norm, where
from jaxquad.plant import disturbances, rotors, sensors
from jaxquad.plant.disturbances import Disturbance
from jaxquad.plant.dynamics import PlantState, plant_derivative, saturate
from jaxquad.plant.rotors import Rotors
from jaxquad.plant.sensors import SensorNoise
from jaxquad.plant.truth_model import TruthModel, true_parameters
from jaxquad.plant.vehicle import Vehicle
from jaxquad.sim import metrics as metrics_lib
from jaxquad.sim.integrators import INTEGRATORS

__all__ = ["MODES", "Plant", "Result", "SimConfig", "Simulator", "Trajectory", "rollout"]

MODES = ("continuous", "sampled")


class Plant(NamedTuple):
    """The true vehicle and what the controller cannot know about it.

    Attributes:
        vehicle: Vehicle, nominal parameters and limits.
        truth: TruthModel, the variation of mass and inertia.
        disturbance: optional Disturbance, external force and torque (None: none).
        sensors: optional SensorNoise, errors in what the controller sees (None: exact).
        rotors: optional Rotors, the rotor model between command and vehicle (None: the command's
            thrust and torque act directly, within ``vehicle.max_thrust`` and ``max_torque``).
    """

    vehicle: Vehicle
    truth: TruthModel
    disturbance: Disturbance | None = None
    sensors: SensorNoise | None = None
    rotors: Rotors | None = None


@dataclass(frozen=True)
class SimConfig:
    """Static settings of a rollout.

    Attributes:
        dt: plant integration step [s].
        duration: simulated time [s]; a multiple of the step.
        integrator: ``"rk4"`` or ``"euler"``.
        mode: ``"continuous"`` or ``"sampled"``.
        control_substeps: plant steps per control period in sampled mode.
        delay_steps: control periods between a command's computation and its application
            (sampled mode; 0: none).
        mixer_smoothing: width of the smooth rotor mixer (``rotors.mix``; 0: the hard mixer).
        log_every: record every k-th step in the trajectory; 0 records none (metrics only).
        metrics_window: length of the final evaluation window [s].
        settle_time: start of the settled phase for the max position error [s].
        max_position_error: divergence bound on ‖p − p_d‖ [m].
        max_speed: divergence bound on ‖v‖ [m/s].
        max_rate: divergence bound on ‖ω‖ [rad/s].
    """

    dt: float = 1e-3
    duration: float = 100.0
    integrator: str = "rk4"
    mode: str = "continuous"
    control_substeps: int = 1
    delay_steps: int = 0
    mixer_smoothing: float = 0.0
    log_every: int = 1
    metrics_window: float = 10.0
    settle_time: float = 20.0
    max_position_error: float = 100.0
    max_speed: float = 30.0
    max_rate: float = 15.0

    @property
    def step(self) -> float:
        """Length of one logged step (the control period in sampled mode) [s]."""
        return self.dt * (self.control_substeps if self.mode == "sampled" else 1)

    @property
    def n_steps(self) -> int:
        """Number of steps in the run."""
        return int(round(self.duration / self.step))

    @property
    def window(self) -> metrics_lib.MetricsWindow:
        n = self.n_steps
        return metrics_lib.MetricsWindow(
            n_steps=n,
            window_start=max(0, n - int(round(self.metrics_window / self.step))),
            settle_start=min(n, int(round(self.settle_time / self.step))),
            step=self.step,
        )


class Trajectory(NamedTuple):
    """Logged values, leading axis time (R records); frames and units as in their sources.

    t (R,) [s]; pos, vel (R, 3) {I}; quat (R, 4); omega (R, 3) {B}; pos_des (R, 3); quat_des (R, 4);
    omega_des (R, 3); thrust (R,) [N]; torque (R, 3) [N m] (applied: after the limits, or those of the
    rotor speeds); psi_hat, Lambda_hat (R, 3) (the controller's ``estimates``); s_bar (R, 3);
    att_err (R,) [rad]; guard (R,) flag; saturated (R,) flag (a thrust, torque or rotor-speed limit
    acted); rotor_speed (R, 4) [rad/s] (zeros without a rotor model). Inside the scan a record holds
    the component form (Vector3, Quaternion); ``rollout`` stacks the components once, after the scan.
    """

    t: jnp.ndarray
    pos: jnp.ndarray
    vel: jnp.ndarray
    quat: jnp.ndarray
    omega: jnp.ndarray
    pos_des: jnp.ndarray
    quat_des: jnp.ndarray
    omega_des: jnp.ndarray
    thrust: jnp.ndarray
    torque: jnp.ndarray
    psi_hat: jnp.ndarray
    Lambda_hat: jnp.ndarray
    s_bar: jnp.ndarray
    att_err: jnp.ndarray
    guard: jnp.ndarray
    saturated: jnp.ndarray
    rotor_speed: jnp.ndarray


class Result(NamedTuple):
    """``trajectory`` (Trajectory or None when nothing is logged) and ``metrics`` (Metrics)."""

    trajectory: Trajectory | None
    metrics: metrics_lib.Metrics


class _Carry(NamedTuple):
    y: tuple
    acc: metrics_lib.Accumulator
    diverged: jnp.ndarray
    diverge_time: jnp.ndarray


def _all_finite(tree):
    """True when every element of every leaf is finite: one sum, which any NaN or inf poisons."""
    return jnp.isfinite(sum(jnp.sum(x) for x in jax.tree.leaves(tree)))


def _divisor_at_most(n: int, limit: int) -> int:
    """The largest divisor of ``n`` that is at most ``limit``."""
    return max(d for d in range(1, min(n, limit) + 1) if n % d == 0)


def _renormalize(y):
    x, *rest = y
    return (x._replace(quat=quat.normalize(x.quat)), *rest)


def rollout(
    controller, config: SimConfig, gains, plant: Plant, ref, x0: PlantState, progress: Callable | None = None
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
            (up to) 100 equal chunks of the run.

    Returns:
        Result(trajectory, metrics).
    """
    dtype = x0.pos.x.dtype
    integrate = INTEGRATORS[config.integrator]
    vehicle, truth = plant.vehicle, plant.truth
    window = config.window
    h = config.step

    def actuate(x, command):
        """What the vehicle applies for ``command`` at state ``x``: (Command, the rotor speeds' rate
        (None without a rotor model), a () flag that is 1.0 where a limit acted)."""
        if plant.rotors is None:
            applied, saturated = saturate(command, vehicle.max_thrust, vehicle.max_torque)
            return applied, None, saturated
        speeds_command, saturated = rotors.mix(plant.rotors, command, config.mixer_smoothing)
        return (
            rotors.wrench(plant.rotors, x.rotor_speed),
            rotors.motor_rate(plant.rotors, x.rotor_speed, speeds_command),
            saturated,
        )

    def plant_field(x, command, t):
        applied, rotor_rate, saturated = actuate(x, command)
        mass, inertia, inertia_rate = true_parameters(truth, vehicle.mass, vehicle.inertia, t)
        external = None if plant.disturbance is None else disturbances.at(plant.disturbance, t)
        rate = plant_derivative(x, applied, mass, inertia, inertia_rate, vehicle.gravity, external)
        return rate._replace(rotor_speed=rotor_rate), (applied, saturated)

    def advance(y, t, measure):
        """One step from ``y`` at ``t``; ``measure(x)`` is what the controller sees of x."""

        def closed_loop(y, t):
            x, c, queue = y
            command, c_rate, diag = controller.step(gains, c, measure(x), ref, t)
            x_rate, actuation = plant_field(x, command, t)
            return (x_rate, c_rate, jax.tree.map(jnp.zeros_like, queue)), (actuation, diag)

        if config.mode == "continuous":
            return integrate(closed_loop, y, t, config.dt)
        x, c, queue = y
        command, c_rate, diag = controller.step(gains, c, measure(x), ref, t)
        if config.delay_steps:  # apply the command of delay_steps periods ago; queue the new one
            command, queue = (
                jax.tree.map(lambda q: q[0], queue),
                jax.tree.map(lambda q, new: jnp.concatenate([q[1:], new[None]]), queue, command),
            )
        applied, _, saturated = actuate(x, command)  # logged: what acts at the start of the period
        actuation = (applied, saturated)

        def substep(i, x):
            held = lambda x, s: plant_field(x, command, s)
            return integrate(held, x, t + i.astype(dtype) * config.dt, config.dt)[0]

        x = jax.lax.fori_loop(0, config.control_substeps, substep, x)
        c = jax.tree.map(lambda a, b: a + h * b, c, c_rate)
        return (x, c, queue), (actuation, diag)

    def estimates(c):
        """The controller's two logged estimates (``Controller.estimates``), in the run's dtype."""
        return jax.tree.map(lambda a: jnp.asarray(a, dtype), controller.estimates(c))

    c0 = controller.init(gains)
    queue0 = ()
    if config.delay_steps:  # before t = 0 the vehicle flew the command of t = 0
        first = controller.step(gains, c0, x0, ref, jnp.zeros((), dtype))[0]
        queue0 = jax.tree.map(lambda a: jnp.repeat(a[None], config.delay_steps, axis=0), first)
    y0 = (x0, c0, queue0)
    record_structure = []  # the Trajectory's tree structure, known once one_step is traced

    @jax.checkpoint  # reverse mode stores only the carry per step and recomputes the rest
    def one_step(carry: _Carry, k):
        t = k.astype(dtype) * h
        y_in = where(carry.diverged, y0, carry.y)
        if plant.sensors is None:
            measure = lambda x: x
        else:
            errors = sensors.draw(plant.sensors, k, dtype)
            measure = lambda x: sensors.apply(errors, x)
        y_next, ((command, saturated), diag) = advance(y_in, t, measure)
        x_in, c_in, _ = y_in
        position_estimate, attitude_estimate = estimates(c_in)
        pos_err = x_in.pos - diag.pos_des  # the true tracking errors
        att_err = quat.angle(quat.multiply(quat.conjugate(diag.quat_des), x_in.quat))
        y_next = _renormalize(y_next)
        x_next = y_next[0]
        bad = jnp.logical_not(_all_finite(y_next))  # a non-finite command or rate reaches y_next
        bad = bad | (norm(pos_err) > config.max_position_error)
        bad = bad | (norm(x_next.vel) > config.max_speed) | (norm(x_next.omega) > config.max_rate)
        valid = jnp.logical_not(carry.diverged)
        diverged = carry.diverged | bad
        sample = metrics_lib.Sample(
            k,
            pos_err,
            att_err,
            command.thrust,
            command.torque,
            diag.s_bar,
            diag.guard,
            norm(x_in.vel),
            norm(x_in.omega),
            saturated,
        )
        acc = metrics_lib.accumulate(carry.acc, sample, window, valid)
        record = Trajectory(
            t,
            x_in.pos,
            x_in.vel,
            x_in.quat,
            x_in.omega,
            diag.pos_des,
            diag.quat_des,
            diag.omega_des,
            command.thrust,
            command.torque,
            position_estimate,
            attitude_estimate,
            diag.s_bar,
            att_err,
            diag.guard,
            saturated,
            tuple(jnp.zeros(4, dtype) if x_in.rotor_speed is None else x_in.rotor_speed),
        )
        leaves, structure = jax.tree.flatten(record)
        record_structure[:] = [structure]
        record = jnp.where(valid, jnp.stack(leaves, axis=-1), jnp.nan)  # one row, so one store per step
        carry = _Carry(
            y=where(diverged, carry.y, y_next),
            acc=acc,
            diverged=diverged,
            diverge_time=jnp.where(valid & bad, t, carry.diverge_time),
        )
        return carry, record

    # Time is split into chunks (progress is reported once per chunk) of records (one logged
    # step followed by log_every − 1 unlogged ones); without logging a chunk is a plain scan.
    n = config.n_steps
    block = config.log_every if config.log_every > 0 else 1
    n_records = n // block
    n_chunks = _divisor_at_most(n_records, 100)
    per_chunk = n_records // n_chunks

    def unlogged(carry, ks):
        return jax.lax.scan(lambda c, k: (one_step(c, k)[0], None), carry, ks)[0]

    def one_record(carry, r):
        ks = r * block + jnp.arange(block)
        carry, record = one_step(carry, ks[0])
        return unlogged(carry, ks[1:]), record

    @jax.checkpoint  # and per chunk: reverse mode keeps one carry per chunk plus one chunk's steps
    def one_chunk(carry, chunk):
        if progress is not None:
            jax.debug.callback(progress, chunk * per_chunk * block)
        if config.log_every > 0:
            return jax.lax.scan(one_record, carry, chunk * per_chunk + jnp.arange(per_chunk))
        return unlogged(carry, chunk * per_chunk + jnp.arange(per_chunk)), None

    carry0 = _Carry(y0, metrics_lib.init_accumulator(dtype), jnp.asarray(False), jnp.asarray(jnp.nan, dtype))
    carry, records = jax.lax.scan(one_chunk, carry0, jnp.arange(n_chunks))
    if records is not None:
        rows = records.reshape((n_records, -1))
        records = jax.tree.unflatten(record_structure[0], [rows[:, i] for i in range(rows.shape[1])])
        records = Trajectory(
            *(
                f.stack()
                if isinstance(f, (Vector3, quat.Quaternion))
                else jnp.stack(f, axis=-1)
                if isinstance(f, tuple)
                else f
                for f in records
            )
        )
    metrics = metrics_lib.finalize(carry.acc, window, *estimates(carry.y[1]), carry.diverged, carry.diverge_time)
    return Result(trajectory=records, metrics=metrics)


class Simulator:
    """Jitted rollouts of one controller and one SimConfig, traced once per input structure.

    ``run(gains, plant, ref, x0)`` simulates one sample; ``run_batch`` the same with a leading
    sample axis on the arguments named in ``batch_axes`` (default: ``plant`` and ``x0``), as one
    ``vmap``. New gains, samples or initial states reuse the compiled code.
    """

    def __init__(self, controller, config: SimConfig, batch_axes=("plant", "x0")):
        self.controller = controller
        self.config = config
        self.trace_count = 0
        names = ("gains", "plant", "ref", "x0")
        unknown = set(batch_axes) - set(names)
        if unknown:
            raise ValueError(f"batch_axes = {sorted(unknown)}: accepted names are {', '.join(names)}")
        in_axes = tuple(0 if name in batch_axes else None for name in names)

        def single(gains, plant, ref, x0):
            self.trace_count += 1
            return rollout(controller, config, gains, plant, ref, x0)

        self._single = jax.jit(single)
        self._batch = jax.jit(jax.vmap(single, in_axes=in_axes))

    def run(self, gains, plant, ref, x0) -> Result:
        """One sample."""
        return self._single(gains, plant, ref, x0)

    def run_batch(self, gains, plant, ref, x0) -> Result:
        """A batch: leading axis on the arguments of ``batch_axes``."""
        return self._batch(gains, plant, ref, x0)
