"""A Scenario -> the typed ``Setup`` a rollout takes, in a chosen float dtype.

``build`` gives ``Setup(controller, config, gains, plant, reference, x0)``: the law and its gains from
``laws.LAWS``, the static ``SimConfig``, the true ``Plant`` (vehicle, truth model, disturbance, sensor
noise, rotors), the ``Reference`` and the initial ``PlantState``. Nothing here runs: flying a Setup
belongs to ``sim`` and ``studies`` (``studies.compare.own_run``).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad import trajectories
from jaxquad.config import kinds, laws, validate
from jaxquad.config.precision import check_representable
from jaxquad.config.typed import Scenario, Section
from jaxquad.math import quaternion as quat
from jaxquad.math.vector import Vector3
from jaxquad.plant import disturbances, rotors, sensors, signals, truth_model
from jaxquad.plant.dynamics import PlantState
from jaxquad.plant.vehicle import Vehicle
from jaxquad.sim.rollout import Plant, SimConfig
from jaxquad.sim.setup import Setup

__all__ = ["build", "sim_config"]


def _vec(value, dtype) -> Vector3:
    """A number or 3 of them -> Vector3 in ``dtype``."""
    return Vector3.from_array(jnp.asarray(np.broadcast_to(np.asarray(value, dtype=np.float64), (3,)), dtype))


def _or_zero(given: Section, key: str):
    """The value of ``key``, or 0 where the section's kind has no such key."""
    return given.value(key) if key in given.schema() else 0.0


def _signal(given: Section, dtype, axis=None) -> signals.Signal:
    """The Signal of a truth or disturbance section; ``axis`` picks one component of vector keys."""
    kind = given.kind
    pick = (lambda v: v) if axis is None else (lambda v: np.broadcast_to(np.asarray(v, np.float64), (3,))[axis])
    seeded = lambda: jax.random.fold_in(jax.random.PRNGKey(given.seed), 0 if axis is None else axis)
    if kind in ("none", "constant"):
        return signals.constant(pick(_or_zero(given, "value")), dtype)
    if kind == "sinusoid":
        return signals.sinusoid(
            pick(given.amplitude), pick(given.frequency), pick(given.phase), pick(_or_zero(given, "offset")), dtype
        )
    if kind == "step":
        return signals.step(pick(given.time), pick(given.size), pick(given.rise), dtype)
    if kind == "knots":
        values = given.values if axis is None else given.value(kinds.AXES[axis])
        return signals.knots(values, given.start, given.end, dtype)
    if kind == "random_walk":
        return signals.random_walk(seeded(), pick(given.sigma), given.horizon, dtype)
    gust = signals.filtered_noise(seeded(), pick(given.sigma), given.correlation_time, dtype)  # "gust"
    return gust._replace(offset=jnp.asarray(pick(given.mean), dtype))


def _per_axis_signals(given: Section, dtype) -> Vector3:
    return Vector3(*(_signal(given, dtype, axis) for axis in range(3)))


def _vehicle(given: Section, dtype) -> Vehicle:
    """The nominal vehicle of ``[vehicle]``."""
    return Vehicle(
        mass=jnp.asarray(given.mass, dtype),
        inertia=_vec(given.inertia, dtype),
        gravity=jnp.asarray(given.gravity, dtype),
        max_thrust=jnp.asarray(given.max_thrust, dtype),
        max_torque=_vec(given.max_torque, dtype),
    )


def _disturbance(given: Section, dtype) -> disturbances.Disturbance | None:
    """The Disturbance of ``[disturbance.force]`` and ``[disturbance.torque]`` (None when both are "none")."""
    force, torque = given.force, given.torque
    if (force.kind, torque.kind) == ("none", "none"):
        return None
    return disturbances.Disturbance(force=_per_axis_signals(force, dtype), torque=_per_axis_signals(torque, dtype))


def _sensor_noise(given: Section, dtype) -> sensors.SensorNoise | None:
    """The SensorNoise of ``[sensors]`` (None when every sigma is 0)."""
    sigmas = {
        "position": given.position_sigma,
        "velocity": given.velocity_sigma,
        "attitude": math.radians(given.attitude_sigma_deg),
        "rate": given.rate_sigma,
    }
    if not any(sigma > 0.0 for sigma in sigmas.values()):
        return None
    return sensors.SensorNoise(
        **{name: jnp.asarray(sigma, dtype) for name, sigma in sigmas.items()}, key=jax.random.PRNGKey(given.seed)
    )


def _rotors(given: Section, dtype) -> rotors.Rotors | None:
    """The Rotors of ``[vehicle.rotors]`` (None for kind "none")."""
    if given.kind == "none":
        return None
    layout = rotors.x_layout if given.kind == "x" else rotors.plus_layout
    terms = {name: getattr(given, name) for name in ("k_f_linear", "k_m_linear", "inertia")}
    terms = {name: value or None for name, value in terms.items()}  # a term of size 0 is left out
    drag = np.broadcast_to(np.asarray(given.drag, dtype=np.float64), (3,))
    terms["drag"] = drag if drag.any() else None
    terms.update(rise=given.rise, fall=given.fall)
    return layout(
        given.arm_length, given.k_f, given.k_m, given.time_constant, given.speed_min, given.speed_max, dtype, **terms
    )


def _plant(scenario: Scenario, vehicle: Vehicle, dtype) -> Plant:
    """The true plant: the vehicle, its truth model, disturbance, sensor noise and rotors."""
    truth = truth_model.TruthModel(
        mass=_signal(scenario.truth.mass, dtype), inertia=_per_axis_signals(scenario.truth.inertia, dtype)
    )
    return Plant(
        vehicle,
        truth,
        _disturbance(scenario.disturbance, dtype),
        _sensor_noise(scenario.sensors, dtype),
        _rotors(scenario.vehicle.rotors, dtype),
    )


def _reference(given: Section, dtype) -> trajectories.Reference:
    """The Reference of ``[reference]``."""
    yaw = (given.yaw, given.yaw_rate, given.yaw_amplitude, given.yaw_frequency, given.yaw_phase)
    kind = given.kind
    if kind == "paper":
        return trajectories.paper_reference(dtype)._replace(yaw=trajectories.Yaw(*(jnp.asarray(c, dtype) for c in yaw)))
    if kind == "setpoint":
        return trajectories.setpoint(given.position, yaw, dtype)
    if kind == "circle":
        return trajectories.circle(given.center, given.radius, given.angular_rate, yaw, dtype)
    if kind == "helix":
        return trajectories.helix(given.center, given.radius, given.angular_rate, given.climb_rate, yaw, dtype)
    if kind == "figure8":
        return trajectories.figure8(given.center, given.size, given.angular_rate, yaw, dtype)
    return trajectories.lissajous(given.center, given.amplitude, given.frequency, given.phase, yaw, dtype)


def sim_config(scenario: Scenario) -> SimConfig:
    """The static SimConfig of ``[integration]``, ``[divergence]``, ``[metrics]``, ``[output]`` and the mixer."""
    integ, div, met, out = scenario.integration, scenario.divergence, scenario.metrics, scenario.output
    sampled = integ.mode == "sampled"
    attitude, steps = validate.periods(integ)
    rotor_keys = scenario.vehicle.rotors
    return SimConfig(
        dt=integ.dt,
        duration=integ.duration,
        integrator=integ.method,
        mode=integ.mode,
        control_substeps=int(round(attitude / integ.dt)) if sampled else 1,
        attitude_steps=steps if sampled else 1,
        delay_steps=int(round(integ.delay / attitude)) if sampled else 0,
        mixer_smoothing=rotor_keys.smoothing if "smoothing" in rotor_keys.schema() else SimConfig.mixer_smoothing,
        log_every=out.log_every if out.trajectory or out.figures else 0,  # the figures draw the records
        metrics_window=met.window,
        settle_time=met.settle_time,
        max_position_error=div.max_position_error,
        max_speed=div.max_speed,
        max_rate=div.max_rate,
    )


def _initial_state(given: Section, plant: Plant, reference: trajectories.Reference, dtype) -> PlantState:
    """PlantState at t = 0 of ``[initial]``: p(0) = p_d(0) + position_error; the rotors at the nominal
    hover speed."""
    f = lambda v: jnp.asarray(v, dtype)
    if given.quaternion is not None:
        q0 = quat.normalize(quat.Quaternion(*(f(c) for c in given.quaternion)))
    else:
        q0 = quat.from_axis_angle(_vec(given.attitude_axis, dtype), f(math.radians(given.attitude_angle_deg)))
    x0 = PlantState(
        pos=trajectories.position(reference, f(0.0)) + _vec(given.position_error, dtype),
        vel=_vec(given.velocity, dtype),
        quat=q0,
        omega=_vec(given.omega, dtype),
    )
    model, vehicle = plant.rotors, plant.vehicle
    if model is None:
        return x0
    hover = jnp.clip(rotors.hover_speed(model, vehicle.mass, vehicle.gravity), model.speed_min, model.speed_max)
    return x0._replace(rotor_speed=jnp.full(4, hover, dtype))


def build(scenario: Scenario, dtype=jnp.float64) -> Setup:
    """The pytrees of a Scenario, in ``dtype``; ScenarioError for a number that ``dtype`` cannot
    hold (``precision.check_representable``)."""
    check_representable(scenario, dtype)
    vehicle = _vehicle(scenario.vehicle, dtype)
    plant = _plant(scenario, vehicle, dtype)
    reference = _reference(scenario.reference, dtype)
    law = laws.LAWS[scenario.controller.kind]
    controller, gains = law.build(scenario.section, vehicle, dtype)
    x0 = _initial_state(scenario.initial, plant, reference, dtype)
    return Setup(controller, sim_config(scenario), gains, plant, reference, x0)
