"""Monte Carlo samples: the scenario's ``[montecarlo.<group>.<parameter>]`` distributions, drawn
from one PRNG key.

Sample ``i`` of a study with seed ``s`` uses the key ``k_i = fold_in(key(s), i)``, and its
parameter ``p`` the key ``fold_in(k_i, crc32(p))``. A sample therefore depends on neither the chunk
it is drawn in nor the other samples, and adding a distribution leaves every other parameter's
draws unchanged. For a parameter of shape ``S`` (``()`` or ``(3,)``, components independent):

    uniform   x = low + (high − low) u,   u ~ U[0, 1)
    normal    x = mean + std z,           z ~ N(0, 1) truncated to [(low − mean)/std, (high − mean)/std]
    choice    x = values[j],              P(j) = weights[j] / Σ weights

The attitude dispersion rotates Q(0) by a drawn angle α about a uniformly random body axis:
``n = g/‖g‖`` with ``g ~ N(0, I₃)``, ``Q(0) ← Q(0) ⊗ [cos α/2, sin α/2 n]``. A drawn random-walk
intensity σ draws new coefficients ``z_k ~ N(0, 1)`` per sample over the run's duration
(``signals.random_walk``). With measurement errors on, every sample draws its own from
``fold_in(k_i, crc32("sensors"))``. Drawn truth and gain values replace the scenario's; drawn
initial-state values are added to it (``schema.OFFSET_GROUPS``).
"""

from __future__ import annotations

import math
import zlib
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad.config.schema import DISPERSED
from jaxquad.controllers import gains as gain_paths
from jaxquad.math import quaternion as quat
from jaxquad.math.vector import Vector3
from jaxquad.plant import disturbances, signals, truth_model
from jaxquad.plant.dynamics import PlantState
from jaxquad.sim.rollout import Plant

__all__ = ["ATTITUDE_AXIS", "Dispersion", "Sample", "dispersions", "draw", "draw_jit"]

ATTITUDE_AXIS = "initial.attitude_axis"  # the column of the drawn rotation axes
GUST_CORRELATION_TIME = 1.0  # [s], of the gusts drawn by montecarlo.disturbance.*.gust_sigma


class Dispersion(NamedTuple):
    """One dispersed parameter (static, hashable).

    Attributes:
        name: ``"group.parameter"``, e.g. ``"truth.mass.amplitude"``.
        kind: ``"uniform"``, ``"normal"`` or ``"choice"``.
        shape: ``()`` or ``(3,)``.
        args: uniform ``(low, high)``; normal ``(mean, std, low, high)``; choice ``(values, weights)``;
            each entry a float or a tuple of floats (of the shape, or the choice's values).
    """

    name: str
    kind: str
    shape: tuple
    args: tuple


class Sample(NamedTuple):
    """What differs between samples: ``gains``, ``plant`` (Plant) and ``x0`` (PlantState); batched
    pytrees have a leading sample axis on every leaf."""

    gains: Any
    plant: Plant
    x0: PlantState


def _frozen(value, shape):
    arr = np.broadcast_to(np.asarray(value, dtype=np.float64), shape)
    return float(arr) if arr.ndim == 0 else tuple(float(v) for v in arr)


def dispersions(doc: dict) -> tuple:
    """The dispersed parameters of a validated scenario, in the order of ``schema.DISPERSED``."""
    out = []
    for group, parameters in DISPERSED.items():
        node = doc.get("montecarlo", {})
        for part in group.split("."):
            node = node.get(part, {})
        for name, base in parameters.items():
            spec = node.get(name, {})
            kind = spec.get("kind", "fixed")
            shape = (3,) if base.type == "vec3" else ()
            if kind == "uniform":
                args = (_frozen(spec["low"], shape), _frozen(spec["high"], shape))
            elif kind == "normal":
                low = spec.get("low", -math.inf if base.low is None else base.low)
                high = spec.get("high", math.inf if base.high is None else base.high)
                args = tuple(_frozen(v, shape) for v in (spec["mean"], spec["std"], low, high))
            elif kind == "choice":
                values = spec["values"]
                weights = spec.get("weights", [1.0] * len(values))
                args = (_frozen(values, (len(values),)), _frozen(weights, (len(values),)))
            else:
                continue
            out.append(Dispersion(f"{group}.{name}", kind, shape, args))
    return tuple(out)


def _key_of(key, name: str):
    return jax.random.fold_in(key, np.uint32(zlib.crc32(name.encode())))


def _draw_value(key, dispersion: Dispersion, dtype):
    """One parameter's value, shape ``dispersion.shape``, from its own key (module docstring)."""
    arr = lambda v: jnp.asarray(v, dtype)
    shape = dispersion.shape
    if dispersion.kind == "uniform":
        low, high = map(arr, dispersion.args)
        return jax.random.uniform(key, shape, dtype, low, high)
    if dispersion.kind == "normal":
        mean, std, low, high = map(arr, dispersion.args)
        return mean + std * jax.random.truncated_normal(key, (low - mean) / std, (high - mean) / std, shape, dtype)
    values, weights = map(arr, dispersion.args)
    return values[jax.random.choice(key, values.shape[0], shape, p=weights / jnp.sum(weights))]


def _per_axis(value, axis):
    """Component ``axis`` of a drawn (3,) value, or the value itself for a scalar parameter."""
    return value if axis is None else value[axis]


def _disturbance(nominal, values: dict, sample_key, dtype):
    """The nominal Disturbance (zero if None) with drawn constant parts and gusts put in."""
    groups = [f"disturbance.{part}" for part in ("force", "torque")]
    if not any(name.startswith(group + ".") for name in values for group in groups):
        return nominal
    if nominal is None:
        zero = signals.per_axis(signals.constant, 0.0, dtype=dtype)
        nominal = disturbances.Disturbance(zero, zero)

    def column(group, old: Vector3) -> Vector3:
        out = []
        for axis, signal in enumerate(old):
            if f"{group}.offset" in values:
                signal = signal._replace(offset=values[f"{group}.offset"][axis])
            if f"{group}.gust_sigma" in values:
                gust = signals.filtered_noise(
                    _key_of(sample_key, f"{group}.gust{axis}"),
                    values[f"{group}.gust_sigma"][axis],
                    GUST_CORRELATION_TIME,
                    dtype,
                )
                signal = signal._replace(
                    series_amplitude=gust.series_amplitude,
                    series_frequency=gust.series_frequency,
                    series_phase=gust.series_phase,
                )
            out.append(signal)
        return Vector3(*out)

    return disturbances.Disturbance(column(groups[0], nominal.force), column(groups[1], nominal.torque))


def _assemble(nominal: Sample, values: dict, sample_key, horizon: float) -> Sample:
    """One sample's core pytrees: ``nominal`` with the drawn ``values`` ({name: array}) put in.

    The only place in the Monte Carlo code that builds Signals, TruthModel, Disturbance, Plant,
    PlantState or gains.
    """
    dtype = nominal.x0.pos.x.dtype

    def variation(group, old: signals.Signal, axis=None) -> signals.Signal:
        get = lambda field, current: (
            _per_axis(values[f"{group}.{field}"], axis) if f"{group}.{field}" in values else current
        )
        new = old._replace(
            amplitude=get("amplitude", old.amplitude),
            frequency=get("frequency", old.frequency),
            phase=get("phase", old.phase),
            step_time=get("step_time", old.step_time),
            step_size=get("step_size", old.step_size),
        )
        if f"{group}.walk_sigma" in values:
            key = _key_of(sample_key, f"{group}.walk" + ("" if axis is None else str(axis)))
            walk = signals.random_walk(key, _per_axis(values[f"{group}.walk_sigma"], axis), horizon, dtype)
            new = new._replace(
                series_amplitude=walk.series_amplitude,
                series_frequency=walk.series_frequency,
                series_phase=walk.series_phase,
            )
        return new

    def per_axis(group, old: Vector3) -> Vector3:
        return Vector3(*(variation(group, s, axis) for axis, s in enumerate(old)))

    truth = truth_model.TruthModel(
        mass=variation("truth.mass", nominal.plant.truth.mass),
        inertia=per_axis("truth.inertia", nominal.plant.truth.inertia),
    )

    plant = nominal.plant._replace(
        truth=truth, disturbance=_disturbance(nominal.plant.disturbance, values, sample_key, dtype)
    )
    if plant.sensors is not None:  # every sample has its own measurement errors
        plant = plant._replace(sensors=plant.sensors._replace(key=jax.random.key_data(_key_of(sample_key, "sensors"))))

    x0 = nominal.x0
    offset = lambda name, current: current + Vector3.from_array(values[name]) if name in values else current
    attitude = x0.quat
    if "initial.attitude_deg" in values:
        turn = quat.from_axis_angle(
            Vector3.from_array(values[ATTITUDE_AXIS]), jnp.deg2rad(values["initial.attitude_deg"])
        )
        attitude = quat.multiply(x0.quat, turn)
    x0 = x0._replace(
        pos=offset("initial.position", x0.pos),
        vel=offset("initial.velocity", x0.vel),
        quat=attitude,
        omega=offset("initial.omega", x0.omega),
    )

    gains = nominal.gains
    for name, value in values.items():
        if name.startswith("controller."):  # a gain of the scenario's law (scenario.validate checks it)
            gains = gain_paths.replace(gains, gain_paths.parse(gains, name.rsplit(".", 1)[1]), value)
    return Sample(gains, plant, x0)


def draw(key, dispersions: tuple, nominal: Sample, indices, horizon: float):
    """Samples ``indices`` of a study (module docstring); pure, jit-able with static dispersions and horizon.

    Args:
        key: the study's PRNG key, ``jax.random.key(seed)``.
        dispersions: tuple of Dispersion (``dispersions(doc)``).
        nominal: the scenario's Sample (unbatched).
        indices: (B,) integer sample indices.
        horizon: run duration [s], the span of a drawn random walk.

    Returns:
        ``(Sample, drawn)``: the batched Sample (leading axis B) and ``{name: (B,) + shape}`` of the
        drawn values (with ``"initial.attitude_axis"`` (B, 3) when the attitude is dispersed).
    """
    dtype = nominal.x0.pos.x.dtype

    def one(index):
        sample_key = jax.random.fold_in(key, index)
        values = {d.name: _draw_value(_key_of(sample_key, d.name), d, dtype) for d in dispersions}
        if "initial.attitude_deg" in values:
            direction = jax.random.normal(_key_of(sample_key, ATTITUDE_AXIS), (3,), dtype)
            values[ATTITUDE_AXIS] = direction / jnp.linalg.norm(direction)
        return _assemble(nominal, values, sample_key, horizon), values

    return jax.vmap(one)(jnp.asarray(indices, jnp.uint32))


# ``draw`` compiled once per (dispersions, horizon), shared by every caller.
draw_jit = jax.jit(draw, static_argnums=(1, 4))
