"""Monte Carlo samples: distributions of named parameters and gains, drawn from one PRNG key.

Sample ``i`` of a study with seed ``s`` uses the key ``k_i = fold_in(key(s), i)``, and its
parameter ``p`` the key ``fold_in(k_i, crc32(p))`` (``p`` the Dispersion's ``name``). A sample
therefore depends on neither the chunk it is drawn in nor the other samples, and adding a
distribution leaves every other parameter's draws unchanged. For a parameter of shape ``S`` (``()``
or ``(3,)``, components independent):

    Uniform   x = low + (high − low) u,   u ~ U[0, 1)
    Normal    x = mean + std z,           z ~ N(0, 1) truncated to [(low − mean)/std, (high − mean)/std]
    Choice    x = values[j],              P(j) = weights[j] / Σ weights

A Dispersion addresses either a parameter of ``PARAMETERS`` by its name (``truth.mass.amplitude``,
``initial.position``, ...) or a gain by its path in the law's gains pytree (``gain``, through
``jaxquad.controllers.gains.parse``). The attitude dispersion rotates Q(0) by a drawn angle α about
a uniformly random body axis: ``n = g/‖g‖`` with ``g ~ N(0, I₃)``, ``Q(0) ← Q(0) ⊗ [cos α/2, sin α/2 n]``.
A drawn random-walk intensity σ draws new coefficients ``z_k ~ N(0, 1)`` per sample over the run's
duration (``signals.random_walk``). With measurement errors on, every sample draws its own from
``fold_in(k_i, crc32("sensors"))``. Drawn truth, disturbance and gain values replace the nominal
ones; drawn ``initial.*`` values are added to the nominal initial state.
"""

from __future__ import annotations

import math
import zlib
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.extend import core as jax_core

from jaxquad.controllers import gains as gain_paths
from jaxquad.math import quaternion as quat
from jaxquad.math.vector import Vector3
from jaxquad.plant import disturbances, signals, truth_model
from jaxquad.plant.dynamics import PlantState
from jaxquad.sim.rollout import Plant

__all__ = [
    "ATTITUDE_AXIS",
    "PARAMETERS",
    "Choice",
    "Dispersion",
    "DispersionError",
    "Normal",
    "Sample",
    "Uniform",
    "axes",
    "draw",
    "draw_jit",
    "gain",
    "parameter",
]

ATTITUDE_AXIS = "initial.attitude_axis"  # the column of the drawn rotation axes
GUST_CORRELATION_TIME = 1.0  # [s], of the gusts drawn for disturbance.*.gust_sigma

_SIGNAL_FIELDS = ("amplitude", "frequency", "phase", "step_time", "step_size", "walk_sigma")
# Dispersible parameters other than gains: name -> shape. Truth and disturbance values replace the
# nominal ones (per component for (3,)); initial.* are offsets [m, m/s, rad/s] and the angle [deg].
PARAMETERS = {
    **{f"truth.mass.{field}": () for field in _SIGNAL_FIELDS},
    **{f"truth.inertia.{field}": (3,) for field in _SIGNAL_FIELDS},
    "initial.position": (3,),
    "initial.velocity": (3,),
    "initial.omega": (3,),
    "initial.attitude_deg": (),
    **{f"disturbance.{part}.{field}": (3,) for part in ("force", "torque") for field in ("offset", "gust_sigma")},
}


class DispersionError(ValueError):
    """A dispersion that is not accepted; the message is one line naming it."""


class Uniform(NamedTuple):
    """``x ~ U[low, high)``; each bound a float or a tuple of the parameter's shape."""

    low: Any
    high: Any


class Normal(NamedTuple):
    """``x ~ N(mean, std²)`` truncated to ``[low, high]``; each a float or a tuple of the parameter's shape."""

    mean: Any
    std: Any
    low: Any = -math.inf
    high: Any = math.inf


class Choice(NamedTuple):
    """``x = values[j]`` with ``P(j) = weights[j] / Σ weights`` (equal weights when None)."""

    values: Any
    weights: Any = None


class Dispersion(NamedTuple):
    """One dispersed parameter (static, hashable): build it with ``parameter`` or ``gain``.

    Attributes:
        name: the column of its drawn values and the salt of its key (module docstring).
        distribution: Uniform, Normal or Choice, every entry a float or a tuple of floats.
        shape: ``()`` or ``(3,)``.
        gain: the gain's path in the gains pytree (``gains.GainPath``), or None for a parameter of
            ``PARAMETERS`` (then ``name`` is its name).
    """

    name: str
    distribution: Uniform | Normal | Choice
    shape: tuple
    gain: gain_paths.GainPath | None = None


class Sample(NamedTuple):
    """What differs between samples: ``gains``, ``plant`` (Plant) and ``x0`` (PlantState); batched
    pytrees have a leading sample axis on every leaf."""

    gains: Any
    plant: Plant
    x0: PlantState


def _frozen(name: str, field: str, value, shape):
    """A float, or a tuple of floats of ``shape``; DispersionError unless ``value`` broadcasts to it."""
    try:
        arr = np.broadcast_to(np.asarray(value, dtype=np.float64), shape)
    except (TypeError, ValueError):
        accepted = "a number" + (f" or {shape[0]} numbers" if shape else "")
        raise DispersionError(f"{name}.{field} = {value!r}: expected {accepted}") from None
    return float(arr) if arr.ndim == 0 else tuple(float(v) for v in arr)


def _checked(name: str, distribution, shape: tuple):
    """``distribution`` with every entry frozen (``_frozen``) and its relations checked."""
    if isinstance(distribution, Uniform):
        low, high = (_frozen(name, f, v, shape) for f, v in zip(Uniform._fields, distribution))
        if np.any(np.asarray(high) < np.asarray(low)):
            raise DispersionError(f"{name}.high = {high!r}: expected >= {name}.low = {low!r} in every component")
        return Uniform(low, high)
    if isinstance(distribution, Normal):
        mean, std, low, high = (_frozen(name, f, v, shape) for f, v in zip(Normal._fields, distribution))
        if np.any(np.asarray(std) <= 0.0) or np.any(np.asarray(high) <= np.asarray(low)):
            raise DispersionError(f"{name} = {distribution!r}: expected std > 0 and high > low in every component")
        return Normal(mean, std, low, high)
    if isinstance(distribution, Choice):
        count = len(np.atleast_1d(distribution.values))
        weights = [1.0] * count if distribution.weights is None else distribution.weights
        values, weights = (
            _frozen(name, f, v, (count,)) for f, v in zip(Choice._fields, (distribution.values, weights))
        )
        if count == 0 or min(weights) < 0.0 or sum(weights) <= 0.0:
            raise DispersionError(
                f"{name}.weights = {weights!r}: expected {count} numbers >= 0, one per value, not all zero"
            )
        return Choice(values, weights)
    raise DispersionError(f"{name} = {distribution!r}: expected a Uniform, Normal or Choice distribution")


def parameter(name: str, distribution) -> Dispersion:
    """The dispersion of the parameter ``name`` of ``PARAMETERS``; DispersionError naming the
    accepted names for another."""
    if name not in PARAMETERS:
        raise DispersionError(f"parameter {name!r}: expected one of {', '.join(PARAMETERS)} (or a gain)")
    return Dispersion(name, _checked(name, distribution, PARAMETERS[name]), PARAMETERS[name])


def gain(gains, name: str, distribution, column: str | None = None) -> Dispersion:
    """The dispersion of the gain ``name`` of the gains pytree ``gains`` (``controllers.gains.parse``:
    ``attitude.mu1``, ``mu1``, ``lambda``, ...), of shape (3,) for a Vector3 gain, else ().

    ``column`` names its column and key (default ``gains.<path>``)."""
    try:
        path = gain_paths.parse(gains, name)
    except gain_paths.GainPathError as err:
        raise DispersionError(f"gain {err}") from None
    shape = (3,) if isinstance(gain_paths.get(gains, path), Vector3) else ()
    column = column or "gains." + ".".join(path)
    if column in PARAMETERS or column == ATTITUDE_AXIS:
        raise DispersionError(f"gain {name!r}: column = {column!r} is a parameter's name; expected another")
    return Dispersion(column, _checked(column, distribution, shape), shape, path)


def _key_of(key, name: str):
    return jax.random.fold_in(key, np.uint32(zlib.crc32(name.encode())))


def _draw_value(key, dispersion: Dispersion, dtype):
    """One parameter's value, shape ``dispersion.shape``, from its own key (module docstring)."""
    distribution = [jnp.asarray(v, dtype) for v in dispersion.distribution]
    shape = dispersion.shape
    if isinstance(dispersion.distribution, Uniform):
        low, high = distribution
        return jax.random.uniform(key, shape, dtype, low, high)
    if isinstance(dispersion.distribution, Normal):
        mean, std, low, high = distribution
        return mean + std * jax.random.truncated_normal(key, (low - mean) / std, (high - mean) / std, shape, dtype)
    values, weights = distribution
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


def _assemble(nominal: Sample, dispersions: tuple, values: dict, sample_key, horizon: float) -> Sample:
    """One sample's core pytrees: ``nominal`` with the drawn ``values`` ({name: array}) of
    ``dispersions`` put in.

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
    for dispersion in dispersions:
        if dispersion.gain is not None:
            gains = gain_paths.replace(gains, dispersion.gain, values[dispersion.name])
    return Sample(gains, plant, x0)


def _draw_sample(sample_key, dispersions: tuple, nominal: Sample, horizon: float):
    """One sample's ``(Sample, {name: drawn value})`` from its key (module docstring)."""
    dtype = nominal.x0.pos.x.dtype
    values = {d.name: _draw_value(_key_of(sample_key, d.name), d, dtype) for d in dispersions}
    if "initial.attitude_deg" in values:
        direction = jax.random.normal(_key_of(sample_key, ATTITUDE_AXIS), (3,), dtype)
        values[ATTITUDE_AXIS] = direction / jnp.linalg.norm(direction)
    return _assemble(nominal, dispersions, values, sample_key, horizon), values


def draw(key, dispersions: tuple, nominal: Sample, indices, horizon: float):
    """Samples ``indices`` of a study (module docstring); pure, jit-able with static dispersions and horizon.

    Args:
        key: the study's PRNG key, ``jax.random.key(seed)``.
        dispersions: tuple of Dispersion (``parameter``, ``gain``), with distinct names.
        nominal: the nominal Sample (unbatched).
        indices: (B,) integer sample indices.
        horizon: run duration [s], the span of a drawn random walk.

    Returns:
        ``(Sample, drawn)``: the batched Sample (leading axis B) and ``{name: (B,) + shape}`` of the
        drawn values (with ``"initial.attitude_axis"`` (B, 3) when the attitude is dispersed).
    """
    one = lambda index: _draw_sample(jax.random.fold_in(key, index), dispersions, nominal, horizon)
    return jax.vmap(one)(jnp.asarray(indices, jnp.uint32))


# ``draw`` compiled once per (dispersions, horizon), shared by every caller.
draw_jit = jax.jit(draw, static_argnums=(1, 4))


def axes(dispersions: tuple, nominal: Sample, horizon: float) -> Sample:
    """The axes tree of a drawn batch: a Sample shaped like one drawn sample whose leaves are 0 where
    the leaf differs between samples and None where every sample holds the same value (``nominal``'s,
    or one the draw computes without the sample's key, such as a random walk's frequencies). A batch
    runs with it as ``in_axes`` (``jaxquad.sim.blocks.batched``): a Monte Carlo chunk passes the None
    leaves to the rollout once, unbatched, so that the work that depends on them only is done once
    per step rather than once per sample.

    Found from the data dependencies of one sample's draw: a leaf varies when its value depends on
    the sample's key (a dispersed parameter, a drawn series, the sensors' key), followed through every
    equation of the draw's jaxpr (an equation with one dependent input makes all its outputs
    dependent). The draw itself is the one source: a dispersion's own leaves are not enough, since
    what varies is finer than what a dispersion names (a random walk draws a series' amplitudes from
    the key, not its frequencies or its zero phases; a gust its phases and amplitudes, not its
    frequencies; the attitude angle all four quaternion components; the sensors a key that no
    dispersion names), and a table of such facts beside ``_assemble`` could drift from it. Marking
    every leaf a dispersion sets would also batch a walk's frequencies and phases, and with them its
    sines sin(ω_k t + φ_k), which every sample shares. The dependency rule can only over-mark (an
    output of an equation that reads a dependent input without depending on it would be batched
    needlessly), never leave a varying leaf unbatched.
    """
    closed, shape = jax.make_jaxpr(lambda key: _draw_sample(key, dispersions, nominal, horizon)[0], return_shape=True)(
        jax.random.key(0)
    )
    dependent = set(closed.jaxpr.invars)
    is_dependent = lambda v: not isinstance(v, jax_core.Literal) and v in dependent
    for eqn in closed.jaxpr.eqns:
        if any(is_dependent(v) for v in eqn.invars):
            dependent.update(eqn.outvars)
    return jax.tree.unflatten(jax.tree.structure(shape), [0 if is_dependent(v) else None for v in closed.jaxpr.outvars])
