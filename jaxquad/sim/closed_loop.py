"""The closed loop of one rollout step: actuation, the plant's and the closed loop's vector fields,
and one control step in either mode of ``SimConfig``.

* Actuation: a vehicle with a rotor model (``Plant.rotors``) turns the command into rotor-speed
  commands by the mixer (``rotors.mix``); the rotor speeds follow them by the motor law
  (``rotors.motor_rate``) and give the thrust and torque that act (``rotors.actuation``, with the
  rotors' inertia and drag where the model has them: ``vehicle_field``). Otherwise the command's
  thrust and torque act directly, clipped to the vehicle's limits.
* ``"continuous"`` (the paper's): plant and controller state form one ODE, ``closed_loop_field``,
  integrated with the chosen method; the controller is evaluated at every stage.
* ``"sampled"``: the controller runs every ``control_substeps`` plant steps; its command is held
  (zero-order hold) over those sub-steps and its internal state advances by forward Euler over the
  control period. With ``delay_steps = n`` the command applied is the one computed n periods
  earlier (a transport delay; before t = 0 the vehicle flew the command of t = 0).
* multi-rate ``"sampled"`` (``attitude_steps = A > 1``, a cascade law's ``Controller.loops``): one
  step is a position-loop period T_p = A T_a. At its start the position loop runs on the measured
  state and its outputs are held over the period: the thrust, Q_d (or η_d) with ω_d and ω̇_d, ṽ and
  p_d. Inside it, the attitude loop runs every T_a = ``control_substeps`` dt on the held values and
  its own measurement (the sensor errors of attitude period k A + j), its command held over its
  ``control_substeps`` plant steps. Each loop's adaptation advances by forward Euler over its own
  period: the attitude loop's fields (Λ̂) by T_a after each of its updates, the position loop's (ψ̂,
  m̂) by T_p at the period's end, from their rates at its start. A delay of n attitude periods
  queues the attitude loop's commands as the sampled step queues its own. With A = 1 it does the
  sampled step's operations, in a program that XLA fuses otherwise (equal to round-off), so
  ``control_step`` takes the sampled step itself there. The step logs what acts at the period's start.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from jaxquad.math.vector import Vector3
from jaxquad.plant import disturbances, rotors, sensors
from jaxquad.plant.disturbances import Disturbance
from jaxquad.plant.dynamics import Command, PlantState, plant_derivative, saturate
from jaxquad.plant.rotors import Rotors
from jaxquad.plant.sensors import SensorNoise
from jaxquad.plant.truth_model import TruthModel, true_parameters
from jaxquad.plant.vehicle import Vehicle
from jaxquad.sim.config import SimConfig
from jaxquad.sim.integrators import INTEGRATORS

__all__ = [
    "ClosedLoop",
    "LoopState",
    "Plant",
    "actuate",
    "closed_loop_field",
    "control_step",
    "initial_state",
    "plant_field",
    "vehicle_field",
]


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
class ClosedLoop:
    """What stays fixed over a run: the ``controller`` (Controller), its ``gains`` pytree, the ``plant``
    (Plant), the reference pytree ``ref`` (trajectories.Reference) and the ``config`` (SimConfig).

    ``epoch`` () [s], where set, is the start of the clock that the fields' time arguments count from:
    ``ref`` is then ``trajectories.rebased`` to it and the plant runs at ``epoch + t``
    (``time_loop``'s float32 clock). None: the time arguments are the run's time.
    """

    controller: Any
    config: SimConfig
    gains: Any
    plant: Plant
    ref: Any
    epoch: Any = None


class LoopState(NamedTuple):
    """The state a rollout advances: ``plant`` (PlantState), ``controller`` (the law's state pytree) and
    ``queue``, the commands in flight (a Command with a leading axis of ``delay_steps``, oldest first;
    ``()`` without a delay)."""

    plant: PlantState
    controller: Any
    queue: Any = ()


def actuate(loop: ClosedLoop, x: PlantState, command: Command):
    """What the vehicle applies for ``command`` at state ``x`` (module docstring).

    Returns:
        the applied Command (thrust () [N], torque Vector3 {B} [N m]), the rotor speeds' rate (tuple of
        four () [rad/s²]; None without a rotor model) and a () flag, 1.0 where a limit acted.
    """
    plant = loop.plant
    if plant.rotors is None:
        applied, saturated = saturate(command, plant.vehicle.max_thrust, plant.vehicle.max_torque)
        return applied, None, saturated
    speeds_command, saturated = rotors.mix(plant.rotors, command, loop.config.mixer_smoothing)
    applied, rotor_rate = rotors.actuation(plant.rotors, x, speeds_command)
    return applied, rotor_rate, saturated


def vehicle_field(plant: Plant, x: PlantState, applied: Command, rotor_rate, t) -> PlantState:
    """The true plant's ``ẋ`` (PlantState of rates) at time ``t`` [s] of the run with ``applied`` acting
    (thrust () [N], torque Vector3 {B} [N m]) and the rotor speeds' rate ``rotor_rate`` ((4,) [rad/s²];
    None without a rotor model): the true m(t), J(t), J̇(t), the disturbance's force and torque, and
    the rotors' drag where they have one."""
    vehicle = plant.vehicle
    mass, inertia, inertia_rate = true_parameters(plant.truth, vehicle.mass, vehicle.inertia, t)
    external = None if plant.disturbance is None else disturbances.at(plant.disturbance, t)
    if plant.rotors is not None and plant.rotors.drag is not None:
        drag = rotors.drag_force(plant.rotors, x.quat, x.vel)
        external = (drag, Vector3.full(0.0, drag.x.dtype)) if external is None else (external[0] + drag, external[1])
    rate = plant_derivative(x, applied, mass, inertia, inertia_rate, vehicle.gravity, external)
    return rate._replace(rotor_speed=rotor_rate)


def plant_field(loop: ClosedLoop, x: PlantState, command: Command, t):
    """The true plant's ``ẋ`` (PlantState of rates) under ``command`` at time ``t`` [s] of the loop's
    clock (the run's time ``epoch + t``; ``vehicle_field``), with the actuation ``(applied Command,
    saturation flag ())`` as aux."""
    t = t if loop.epoch is None else loop.epoch + t
    applied, rotor_rate, saturated = actuate(loop, x, command)
    return vehicle_field(loop.plant, x, applied, rotor_rate, t), (applied, saturated)


def _measured(errors, x: PlantState) -> PlantState:
    """What the controller sees of ``x``: ``x`` itself, or ``x`` corrupted by the sensor ``errors``."""
    return x if errors is None else sensors.apply(errors, x)


def closed_loop_field(loop: ClosedLoop, errors, y, t):
    """``(ẋ, ċ)`` of ``y = (x, c)`` (PlantState, controller state) at time ``t`` [s]: the plant under the
    controller's command, ``c`` by the controller's state rate; aux ``((applied Command, saturation
    flag), Diagnostics)``. ``errors``: the step's sensor errors (``sensors.Errors``; None: exact)."""
    x, c = y
    command, c_rate, diagnostics = loop.controller.step(loop.gains, c, _measured(errors, x), loop.ref, t)
    x_rate, actuation = plant_field(loop, x, command, t)
    return (x_rate, c_rate), (actuation, diagnostics)


def _continuous_step(loop: ClosedLoop, errors, y: LoopState, t):
    """One integrator step of ``closed_loop_field`` over ``dt``."""
    integrate = INTEGRATORS[loop.config.integrator]
    field = functools.partial(closed_loop_field, loop, errors)
    (x, c), aux = integrate(field, (y.plant, y.controller), t, loop.config.dt)
    return y._replace(plant=x, controller=c), aux


def _held(loop: ClosedLoop, x: PlantState, command: Command, start) -> PlantState:
    """``x`` after ``control_substeps`` plant steps from ``start`` [s] with ``command`` held (zero-order hold)."""
    config = loop.config
    integrate = INTEGRATORS[config.integrator]

    def substep(i, x):
        held = lambda x, s: plant_field(loop, x, command, s)
        return integrate(held, x, start + i.astype(start.dtype) * config.dt, config.dt)[0]

    return jax.lax.fori_loop(0, config.control_substeps, substep, x)


def _delayed(config: SimConfig, queue, command) -> tuple:
    """``(command applied, queue)``: with ``delay_steps``, the command of that many periods ago, the new
    one queued; without, ``command`` itself."""
    if not config.delay_steps:
        return command, queue
    return (
        jax.tree.map(lambda q: q[0], queue),
        jax.tree.map(lambda q, new: jnp.concatenate([q[1:], new[None]]), queue, command),
    )


def _sampled_step(loop: ClosedLoop, errors, y: LoopState, t):
    """One control period: the command (delayed through the queue), held over ``control_substeps``
    plant steps; the controller's state by forward Euler over the period."""
    config = loop.config
    x, c, queue = y
    command, c_rate, diagnostics = loop.controller.step(loop.gains, c, _measured(errors, x), loop.ref, t)
    command, queue = _delayed(config, queue, command)
    applied, _, saturated = actuate(loop, x, command)  # logged: what acts at the start of the period
    x = _held(loop, x, command, t)
    c = jax.tree.map(lambda a, b: a + config.step * b, c, c_rate)
    return LoopState(x, c, queue), ((applied, saturated), diagnostics)


def _advanced(c, rates: dict, period):
    """The controller state ``c`` with the fields of ``rates`` advanced by forward Euler over ``period`` [s]."""
    return c._replace(
        **{name: jax.tree.map(lambda a, b: a + period * b, getattr(c, name), rate) for name, rate in rates.items()}
    )


def _multirate_step(loop: ClosedLoop, errors_at, y: LoopState, t):
    """One position-loop period of ``attitude_steps`` attitude-loop periods (module docstring);
    ``errors_at(j)``: the sensor errors of attitude period j of this step (None: exact)."""
    config = loop.config
    outer, inner = loop.controller.loops
    period = config.dt * config.control_substeps  # T_a [s]
    x, c, queue = y
    held, outer_rate = outer(loop.gains, c, _measured(errors_at(0), x), loop.ref, t)

    def attitude_period(j, x, c, queue):
        command, inner_rate, diagnostics = inner(loop.gains, c, _measured(errors_at(j), x), held)
        command, queue = _delayed(config, queue, command)
        applied, _, saturated = actuate(loop, x, command)
        x = _held(loop, x, command, t + jnp.asarray(j, t.dtype) * period)
        return (x, _advanced(c, inner_rate, period), queue), ((applied, saturated), diagnostics)

    carry, logged = attitude_period(0, x, c, queue)
    x, c, queue = jax.lax.fori_loop(1, config.attitude_steps, lambda j, xcq: attitude_period(j, *xcq)[0], carry)
    return LoopState(x, _advanced(c, outer_rate, config.step), queue), logged


def control_step(loop: ClosedLoop, errors_at, y: LoopState, t):
    """One step (one control period; a position-loop period when the loops run apart) from ``y`` at
    ``t`` [s] in the config's mode (module docstring); ``errors_at(j)`` gives the sensor errors
    (``sensors.Errors``; None: exact) of the step's j-th attitude period (j = 0 but in multi-rate mode).

    Returns:
        the next LoopState (not renormalised) and ``((applied Command, saturation flag ()), Diagnostics)``
        at the start of the step.
    """
    if loop.config.mode == "continuous":
        return _continuous_step(loop, errors_at(0), y, t)
    if loop.config.attitude_steps > 1:
        if loop.controller.loops is None:
            raise ValueError(
                f"SimConfig.attitude_steps = {loop.config.attitude_steps}: the loops run apart only for a "
                "controller with Controller.loops (a cascade law); this one has none (attitude_steps = 1 runs it)"
            )
        return _multirate_step(loop, errors_at, y, t)
    return _sampled_step(loop, errors_at(0), y, t)


def initial_state(loop: ClosedLoop, x0: PlantState) -> LoopState:
    """The LoopState at t = 0: ``x0``, the controller's ``init`` and, with a delay in sampled mode, a
    queue holding the command of t = 0 (what the vehicle flew before t = 0)."""
    c0 = loop.controller.init(loop.gains)
    queue0 = ()
    if loop.config.mode == "sampled" and loop.config.delay_steps:
        first = loop.controller.step(loop.gains, c0, x0, loop.ref, jnp.zeros((), x0.pos.x.dtype))[0]
        queue0 = jax.tree.map(lambda a: jnp.repeat(a[None], loop.config.delay_steps, axis=0), first)
    return LoopState(x0, c0, queue0)
