"""A validated scenario dict -> the typed ``Setup`` a rollout takes, in a chosen float dtype.

``build`` gives ``Setup(controller, config, gains, plant, reference, x0)``: the law and its gains from
``laws.LAWS``, the static ``SimConfig``, the true ``Plant`` (vehicle, truth model, disturbance, sensor
noise, rotors), the ``Reference`` and the initial ``PlantState``; ``own_run`` flies it.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad import trajectories
from jaxquad.config import laws
from jaxquad.config.lookup import values
from jaxquad.config.precision import check_representable
from jaxquad.math import quaternion as quat
from jaxquad.math.vector import Vector3
from jaxquad.plant import disturbances, rotors, sensors, signals, truth_model
from jaxquad.plant.dynamics import PlantState
from jaxquad.plant.vehicle import Vehicle
from jaxquad.sim import metrics as metrics_lib
from jaxquad.sim.rollout import Plant, SimConfig, rollout
from jaxquad.sim.setup import Setup

__all__ = ["build", "own_run"]


def _vec(value, dtype) -> Vector3:
    """A number or 3 of them -> Vector3 in ``dtype``."""
    return Vector3.from_array(jnp.asarray(np.broadcast_to(np.asarray(value, dtype=np.float64), (3,)), dtype))


def _signal(given: dict, dtype, axis=None) -> signals.Signal:
    """The Signal of a truth or disturbance section; ``axis`` picks one component of vector keys."""
    kind = given["kind"]
    pick = (lambda v: v) if axis is None else (lambda v: np.broadcast_to(np.asarray(v, np.float64), (3,))[axis])
    seeded = lambda: jax.random.fold_in(jax.random.PRNGKey(given["seed"]), 0 if axis is None else axis)
    if kind in ("none", "constant"):
        return signals.constant(pick(given.get("value", 0.0)), dtype)
    if kind == "sinusoid":
        return signals.sinusoid(
            pick(given["amplitude"]),
            pick(given["frequency"]),
            pick(given["phase"]),
            pick(given.get("offset", 0.0)),
            dtype,
        )
    if kind == "step":
        return signals.step(pick(given["time"]), pick(given["size"]), pick(given["rise"]), dtype)
    if kind == "random_walk":
        return signals.random_walk(seeded(), pick(given["sigma"]), given["horizon"], dtype)
    gust = signals.filtered_noise(seeded(), pick(given["sigma"]), given["correlation_time"], dtype)  # "gust"
    return gust._replace(offset=jnp.asarray(pick(given["mean"]), dtype))


def _per_axis_signals(given: dict, dtype) -> Vector3:
    return Vector3(*(_signal(given, dtype, axis) for axis in range(3)))


def _vehicle(given: dict, dtype) -> Vehicle:
    """The nominal vehicle of ``[vehicle]``."""
    return Vehicle(
        mass=jnp.asarray(given["mass"], dtype),
        inertia=_vec(given["inertia"], dtype),
        gravity=jnp.asarray(given["gravity"], dtype),
        max_thrust=jnp.asarray(given["max_thrust"], dtype),
        max_torque=_vec(given["max_torque"], dtype),
    )


def _disturbance(doc: dict, dtype) -> disturbances.Disturbance | None:
    """The Disturbance of ``[disturbance.force]`` and ``[disturbance.torque]`` (None when both are "none")."""
    force, torque = (values(doc, f"disturbance.{part}") for part in ("force", "torque"))
    if (force["kind"], torque["kind"]) == ("none", "none"):
        return None
    return disturbances.Disturbance(force=_per_axis_signals(force, dtype), torque=_per_axis_signals(torque, dtype))


def _sensor_noise(given: dict, dtype) -> sensors.SensorNoise | None:
    """The SensorNoise of ``[sensors]`` (None when every sigma is 0)."""
    sigmas = {
        "position": given["position_sigma"],
        "velocity": given["velocity_sigma"],
        "attitude": math.radians(given["attitude_sigma_deg"]),
        "rate": given["rate_sigma"],
    }
    if not any(sigma > 0.0 for sigma in sigmas.values()):
        return None
    return sensors.SensorNoise(
        **{name: jnp.asarray(sigma, dtype) for name, sigma in sigmas.items()}, key=jax.random.PRNGKey(given["seed"])
    )


def _rotors(given: dict, dtype) -> rotors.Rotors | None:
    """The Rotors of ``[vehicle.rotors]`` (None for kind "none")."""
    if given["kind"] == "none":
        return None
    layout = rotors.x_layout if given["kind"] == "x" else rotors.plus_layout
    return layout(
        given["arm_length"],
        given["k_f"],
        given["k_m"],
        given["time_constant"],
        given["speed_min"],
        given["speed_max"],
        dtype,
    )


def _plant(doc: dict, vehicle: Vehicle, dtype) -> Plant:
    """The true plant: the vehicle, its truth model, disturbance, sensor noise and rotors."""
    truth = truth_model.TruthModel(
        mass=_signal(values(doc, "truth.mass"), dtype), inertia=_per_axis_signals(values(doc, "truth.inertia"), dtype)
    )
    return Plant(
        vehicle,
        truth,
        _disturbance(doc, dtype),
        _sensor_noise(values(doc, "sensors"), dtype),
        _rotors(values(doc, "vehicle.rotors"), dtype),
    )


def _reference(given: dict, dtype) -> trajectories.Reference:
    """The Reference of ``[reference]``."""
    yaw = (given["yaw"], given["yaw_rate"], given["yaw_amplitude"], given["yaw_frequency"], given["yaw_phase"])
    kind = given["kind"]
    if kind == "paper":
        return trajectories.paper_reference(dtype)._replace(yaw=trajectories.Yaw(*(jnp.asarray(c, dtype) for c in yaw)))
    if kind == "setpoint":
        return trajectories.setpoint(given["position"], yaw, dtype)
    if kind == "circle":
        return trajectories.circle(given["center"], given["radius"], given["angular_rate"], yaw, dtype)
    if kind == "helix":
        return trajectories.helix(
            given["center"], given["radius"], given["angular_rate"], given["climb_rate"], yaw, dtype
        )
    if kind == "figure8":
        return trajectories.figure8(given["center"], given["size"], given["angular_rate"], yaw, dtype)
    return trajectories.lissajous(given["center"], given["amplitude"], given["frequency"], given["phase"], yaw, dtype)


def _sim_config(doc: dict) -> SimConfig:
    """The static SimConfig of ``[integration]``, ``[divergence]``, ``[metrics]``, ``[output]`` and the mixer."""
    integ, div, met, out = (values(doc, s) for s in ("integration", "divergence", "metrics", "output"))
    sampled = integ["mode"] == "sampled"
    return SimConfig(
        dt=integ["dt"],
        duration=integ["duration"],
        integrator=integ["method"],
        mode=integ["mode"],
        control_substeps=int(round(integ["control_dt"] / integ["dt"])) if sampled else 1,
        delay_steps=int(round(integ["delay"] / integ["control_dt"])) if sampled else 0,
        mixer_smoothing=values(doc, "vehicle.rotors").get("smoothing", SimConfig.mixer_smoothing),
        log_every=out["log_every"] if out["trajectory"] or out["figures"] else 0,  # the figures draw the records
        metrics_window=met["window"],
        settle_time=met["settle_time"],
        max_position_error=div["max_position_error"],
        max_speed=div["max_speed"],
        max_rate=div["max_rate"],
    )


def _initial_state(given: dict, plant: Plant, reference: trajectories.Reference, dtype) -> PlantState:
    """PlantState at t = 0 of ``[initial]``: p(0) = p_d(0) + position_error; the rotors at the nominal
    hover speed."""
    f = lambda v: jnp.asarray(v, dtype)
    if given["quaternion"] is not None:
        q0 = quat.normalize(quat.Quaternion(*(f(c) for c in given["quaternion"])))
    else:
        q0 = quat.from_axis_angle(_vec(given["attitude_axis"], dtype), f(math.radians(given["attitude_angle_deg"])))
    x0 = PlantState(
        pos=trajectories.position(reference, f(0.0)) + _vec(given["position_error"], dtype),
        vel=_vec(given["velocity"], dtype),
        quat=q0,
        omega=_vec(given["omega"], dtype),
    )
    model, vehicle = plant.rotors, plant.vehicle
    if model is None:
        return x0
    hover = jnp.clip(rotors.hover_speed(model, vehicle.mass, vehicle.gravity), model.speed_min, model.speed_max)
    return x0._replace(rotor_speed=jnp.full(4, hover, dtype))


def build(doc: dict, dtype=jnp.float64) -> Setup:
    """The pytrees of a validated scenario, in ``dtype``; ScenarioError for a number that
    ``dtype`` cannot hold (``precision.check_representable``)."""
    check_representable(doc, dtype)
    vehicle = _vehicle(values(doc, "vehicle"), dtype)
    plant = _plant(doc, vehicle, dtype)
    reference = _reference(values(doc, "reference"), dtype)
    law = laws.LAWS[values(doc, "controller")["kind"]]
    controller, gains = law.build(lambda section: values(doc, section), vehicle, dtype)
    x0 = _initial_state(values(doc, "initial"), plant, reference, dtype)
    return Setup(controller, _sim_config(doc), gains, plant, reference, x0)


def own_run(doc: dict, dtype) -> tuple:
    """The logged run of a validated scenario with its own gains and initial state:
    ``(trajectory, metrics)``, each a dict of NumPy arrays (``rollout.Trajectory``, ``metrics.Metrics``;
    ``metrics.named_arrays``: nested fields by dotted names, ``estimates_final.psi_hat``)."""
    setup = build(doc, dtype)
    result = jax.jit(rollout, static_argnums=(0, 1))(
        setup.controller, setup.config, setup.gains, setup.plant, setup.reference, setup.x0
    )
    return metrics_lib.named_arrays(result.trajectory), metrics_lib.named_arrays(result.metrics)
