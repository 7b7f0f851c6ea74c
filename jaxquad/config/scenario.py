"""Scenario files: TOML in, validated plain dicts, then the pytrees a rollout takes.

A scenario is the built-in "paper" scenario (``jaxquad/config/scenarios/paper.toml``) overlaid with a
user's file (or a scenario of the library ``jaxquad/config/scenarios/``, by name) and ``--set key=value``
overrides. ``validate`` checks every key against
``jaxquad.config.schema`` and raises ``ScenarioError`` with a one-line message naming the key, the value
and what is accepted, before anything is traced or compiled. ``build`` turns a valid scenario into
``Setup(controller, config, gains, plant, reference, x0)`` for a chosen float dtype.
"""

from __future__ import annotations

import copy
import math
import tomllib
from importlib import resources
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad import trajectories
from jaxquad.config import laws
from jaxquad.config.schema import KIND_DEFAULTS, KINDED, LAW_SECTIONS, SECTIONS, Key
from jaxquad.math import quaternion as quat
from jaxquad.math.vector import Vector3
from jaxquad.plant import disturbances, rotors, sensors, signals, truth_model
from jaxquad.plant.dynamics import PlantState
from jaxquad.plant.vehicle import Vehicle
from jaxquad.sim import metrics as metrics_lib
from jaxquad.sim.rollout import Plant, SimConfig, rollout
from jaxquad.sim.setup import Setup

__all__ = [
    "ScenarioError",
    "Setup",
    "apply_overrides",
    "build",
    "builtin_names",
    "default_scenario",
    "load",
    "own_run",
    "validate",
    "values",
]


class ScenarioError(ValueError):
    """A scenario key has a value that is not accepted; the message is one line."""


def default_scenario() -> dict:
    """The built-in "paper" scenario as a dict."""
    text = resources.files("jaxquad.config").joinpath("scenarios/paper.toml").read_text()
    return tomllib.loads(text)


def _section(doc: dict, path: str, create=False):
    node = doc
    for part in [p for p in path.split(".") if p]:
        if create:
            node = node.setdefault(part, {})
        else:
            node = node.get(part, {}) if isinstance(node, dict) else {}
    return node


def _overlay(base: dict, update: dict, path="") -> dict:
    """Deep-merge ``update`` into a copy of ``base``; a section whose ``kind`` changes restarts empty."""
    out = copy.deepcopy(base)
    for key, value in update.items():
        full = f"{path}.{key}" if path else key
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            if full in KINDED and "kind" in value and value["kind"] != out[key].get("kind"):
                out[key] = copy.deepcopy(value)
            else:
                out[key] = _overlay(out[key], value, full)
        else:
            out[key] = copy.deepcopy(value)
    return out


def builtin_names() -> tuple:
    """Names of the scenario library (``jaxquad/config/scenarios/NAME.toml``), usable wherever a file is."""
    return tuple(
        sorted(
            f.name[:-5]
            for f in resources.files("jaxquad.config").joinpath("scenarios").iterdir()
            if f.name.endswith(".toml")
        )
    )


def _read(path, option: str) -> dict:
    """A TOML file, or the library scenario of that name when no such file exists."""
    try:
        if not Path(path).exists() and str(path) in builtin_names():
            return tomllib.loads(resources.files("jaxquad.config").joinpath(f"scenarios/{path}.toml").read_text())
        with open(path, "rb") as handle:
            return tomllib.load(handle)
    except FileNotFoundError:
        raise ScenarioError(
            f"{option} = {str(path)!r}: no such file, nor a library scenario (one of {', '.join(builtin_names())})"
        ) from None
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{option} = {str(path)!r}: not valid TOML ({err})") from None


def load(path=None, overrides=(), gains=None) -> dict:
    """Read a scenario: the built-in default, overlaid with the TOML file at ``path`` (if any; a list
    of paths overlays each in turn, later ones over earlier ones), then with the gains file
    ``gains`` (a scenario fragment such as ``jaxquad tune``'s gains.toml) and with ``overrides``
    (strings ``"section.key=value"``, the value in TOML syntax). Validated."""
    doc = default_scenario()
    paths = [] if path is None else list(path) if isinstance(path, (list, tuple)) else [path]
    for option, file in [("--config", p) for p in paths] + [("--gains", gains)]:
        if file is not None:
            doc = _overlay(doc, _read(file, option))
    doc = apply_overrides(doc, overrides)
    validate(doc)
    return doc


def _parse_value(text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word is a string


def apply_overrides(doc: dict, overrides) -> dict:
    """Apply ``"section.key=value"`` strings to a scenario dict (returns a new dict)."""
    for item in overrides:
        if "=" not in item:
            raise ScenarioError(f"--set {item!r}: expected section.key=value")
        dotted, text = item.split("=", 1)
        dotted = dotted.strip()
        section, _, key = dotted.rpartition(".")
        update: dict = {}
        _section(update, section, create=True)[key] = _parse_value(text.strip())
        doc = _overlay(doc, update)
    return doc


def _fail(name, value, key: Key):
    raise ScenarioError(f"{name} = {value!r}: expected {key.accepted()}")


def _check_number(name, value, key: Key, shown):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(name, shown, key)
    if math.isnan(value) or (math.isinf(value) and not (key.allow_inf and value > 0)):
        _fail(name, shown, key)
    if key.low is not None and (value <= key.low if key.open_low else value < key.low):
        _fail(name, shown, key)
    if key.high is not None and value > key.high:
        _fail(name, shown, key)


def _check(name: str, value, key: Key):
    if key.type == "choice":
        if value not in key.choices:
            _fail(name, value, key)
    elif key.type == "str":
        if not isinstance(value, str):
            _fail(name, value, key)
    elif key.type == "bool":
        if not isinstance(value, bool):
            _fail(name, value, key)
    elif key.type == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            _fail(name, value, key)
        _check_number(name, value, key, value)
    elif key.type == "float":
        _check_number(name, value, key, value)
    elif key.type == "list":
        if not isinstance(value, list) or not value:
            _fail(name, value, key)
        for item in value:
            _check_number(name, item, key, value)
    else:  # vec2, vec3, vec4
        size = int(key.type[-1])
        shown = value
        if key.type == "vec3" and isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value] * 3
        if not isinstance(value, list) or len(value) != size:
            _fail(name, shown, key)
        for item in value:
            _check_number(name, item, key, shown)


def _check_section(doc: dict, path: str, keys: dict):
    node = _section(doc, path)
    if not isinstance(node, dict):
        raise ScenarioError(f"{path} = {node!r}: expected a table")
    allowed = set(keys) | ({"kind"} if path in KINDED else set())
    nested = (
        {
            s.split(".")[-1]
            for s in list(SECTIONS) + list(KINDED)
            if s.startswith(path + ".") and s.count(".") == path.count(".") + 1
        }
        if path
        else {s.split(".")[0] for s in list(SECTIONS) + list(KINDED) if s}
    )
    for name, value in node.items():
        full = f"{path}.{name}" if path else name
        if name in nested:
            continue
        if name not in allowed:
            accepted = ", ".join(sorted(allowed | nested)) or "none"
            raise ScenarioError(f"{full} = {value!r}: unknown key; accepted keys here: {accepted}")
        if name in keys:  # a kinded section's "kind" was checked by the caller
            _check(full, value, keys[name])
    for name, key in keys.items():
        if key.required and name not in node:
            raise ScenarioError(
                f"{path}.{name} = (missing): expected {key.accepted()}, required with kind = {node.get('kind')!r}"
            )


def _groups() -> set:
    """Tables that only hold sections (``truth``, ``disturbance``), not keys of their own."""
    paths = set(SECTIONS) | set(KINDED)
    prefixes = {".".join(p.split(".")[:i]) for p in paths for i in range(1, p.count(".") + 1)}
    return prefixes - paths


def validate(doc: dict) -> None:
    """Raise ScenarioError at the first key whose value is not accepted (module docstring)."""
    for path in sorted(_groups()):
        _check_section(doc, path, {})
    for path, keys in SECTIONS.items():
        _check_section(doc, path, keys)
    for path, kinds in KINDED.items():
        node = _section(doc, path)
        kind = node.get("kind", KIND_DEFAULTS.get(path)) if isinstance(node, dict) else None
        if kind not in kinds:
            raise ScenarioError(f"{path}.kind = {kind!r}: expected one of {', '.join(repr(k) for k in kinds)}")
        _check_section(doc, path, kinds[kind])
    _check_distributions(doc)
    _check_dispersed_gains(doc)
    # Relations between keys.
    integ = {**_defaults("integration"), **doc.get("integration", {})}
    dt, duration = integ["dt"], integ["duration"]
    if abs(duration / dt - round(duration / dt)) > 1e-6 * max(1.0, duration / dt):
        raise ScenarioError(
            f"integration.dt = {dt!r}: must divide integration.duration = {duration!r} into a whole number of steps"
        )
    if integ["mode"] == "sampled":
        ratio = integ["control_dt"] / dt
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ScenarioError(
                f"integration.control_dt = {integ['control_dt']!r}: must be a whole multiple of integration.dt = {dt!r}"
            )
        steps = duration / integ["control_dt"]
        if abs(steps - round(steps)) > 1e-6 * max(1.0, steps):
            raise ScenarioError(
                f"integration.control_dt = {integ['control_dt']!r}: must divide integration.duration = {duration!r}"
            )
    if integ["delay"] > 0.0:
        ratio = integ["delay"] / integ["control_dt"]
        if integ["mode"] != "sampled" or abs(ratio - round(ratio)) > 1e-6:
            raise ScenarioError(
                f"integration.delay = {integ['delay']!r}: expected 0, or with integration.mode = "
                "'sampled' a whole multiple of integration.control_dt = "
                f"{integ['control_dt']!r}"
            )
    _check_rotors(doc)
    window = {**_defaults("metrics"), **doc.get("metrics", {})}["window"]
    if window > duration:
        raise ScenarioError(
            f"metrics.window = {window!r}: expected a number > 0 and <= integration.duration = {duration!r}"
        )
    att = {**_defaults("controller.attitude"), **_section(doc, "controller.attitude")}
    if not att["c1"] < att["c2"]:
        raise ScenarioError(
            f"controller.attitude.c1 = {att['c1']!r}: expected c1 < c2 = {att['c2']!r} "
            "(the power c1/c2 must lie in (0, 1))"
        )
    q = _section(doc, "initial").get("quaternion")
    if q is not None and math.sqrt(sum(x * x for x in q)) < 1e-12:
        raise ScenarioError(f"initial.quaternion = {q!r}: expected a quaternion of non-zero norm")
    axis = {**_defaults("initial"), **_section(doc, "initial")}["attitude_axis"]
    axis = [axis] * 3 if isinstance(axis, (int, float)) else axis
    if q is None and math.sqrt(sum(x * x for x in axis)) < 1e-12:
        raise ScenarioError(f"initial.attitude_axis = {axis!r}: expected a non-zero axis")
    log_every = {**_defaults("output"), **doc.get("output", {})}["log_every"]
    n_steps = round(duration / (integ["control_dt"] if integ["mode"] == "sampled" else dt))
    if n_steps % log_every:
        raise ScenarioError(f"output.log_every = {log_every!r}: must divide the {n_steps} steps of the run")


def _check_rotors(doc: dict) -> None:
    """The rotor speed range is not empty, and the rotors can lift the vehicle at the largest mass of a
    constant, sinusoidal or step ``[truth.mass]`` (a random walk is unbounded and not checked)."""
    given = values(doc, "vehicle.rotors")
    if given["kind"] == "none":
        return
    if not given["speed_max"] > given["speed_min"]:
        raise ScenarioError(
            f"vehicle.rotors.speed_max = {given['speed_max']!r}: expected > vehicle.rotors.speed_min "
            f"= {given['speed_min']!r}"
        )
    vehicle, mass = values(doc, "vehicle"), values(doc, "truth.mass")
    growth = {
        "constant": mass.get("value", 0.0),
        "sinusoid": abs(mass.get("amplitude", 0.0)),
        "step": mass.get("size", 0.0),
    }.get(mass["kind"], 0.0)
    weight = vehicle["mass"] * (1.0 + max(0.0, growth)) * vehicle["gravity"]
    lift = 4.0 * given["k_f"] * given["speed_max"] ** 2
    if lift <= weight:
        raise ScenarioError(
            f"vehicle.rotors.speed_max = {given['speed_max']!r}: the rotors' most thrust, 4 k_f "
            f"speed_max^2 = {lift:.4g} N, must exceed the heaviest weight of [truth.mass], "
            f"{weight:.4g} N"
        )


def _check_dispersed_gains(doc: dict) -> None:
    """A dispersed gain must be one of the scenario's law (``controller.kind``)."""
    kind = {**_defaults("controller"), **doc.get("controller", {})}["kind"]
    for path in KIND_DEFAULTS:
        group = path.split(".")[1:-1]
        section = "controller." + group[1] if group[0] == "controller" else None
        if section and _section(doc, path).get("kind", "fixed") != "fixed" and section not in LAW_SECTIONS[kind]:
            raise ScenarioError(
                f"{path} = {_section(doc, path)!r}: controller.kind = {kind!r} has no such gain; its "
                f"gains are in {', '.join(LAW_SECTIONS[kind])}"
            )


def _check_distributions(doc: dict) -> None:
    """Relations inside each ``[montecarlo.<group>.<parameter>]`` distribution (bounds in order, weights)."""
    for path in KIND_DEFAULTS:
        node = _section(doc, path)
        kind = node.get("kind")
        if kind in ("uniform", "normal") and "low" in node and "high" in node:
            low, high = (np.broadcast_to(np.asarray(node[k], dtype=np.float64), (3,)) for k in ("low", "high"))
            strict = kind == "normal"
            if np.any(high <= low if strict else high < low):
                raise ScenarioError(
                    f"{path}.high = {node['high']!r}: expected {'>' if strict else '>='} "
                    f"{path}.low = {node['low']!r} in every component"
                )
        if kind == "choice" and "weights" in node:
            weights = node["weights"]
            if len(weights) != len(node["values"]) or sum(weights) <= 0.0:
                raise ScenarioError(
                    f"{path}.weights = {weights!r}: expected {len(node['values'])} numbers >= 0, "
                    f"one per value, not all zero"
                )


def _defaults(path, kind=None) -> dict:
    keys = KINDED[path][kind] if kind is not None else SECTIONS[path]
    return {name: key.default for name, key in keys.items()}


def values(doc: dict, path: str) -> dict:
    """The keys of section ``path`` of a scenario dict, with the defaults of those it does not give."""
    node = _section(doc, path)
    kind = node.get("kind") if path in KINDED else None
    return {**_defaults(path, kind), **node}


def _vec(value, dtype):
    return Vector3.from_array(jnp.asarray(np.broadcast_to(np.asarray(value, dtype=np.float64), (3,)), dtype))


def _signal(given: dict, dtype, axis=None):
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


def _rotors(given: dict, dtype):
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


def _reference(given: dict, dtype) -> trajectories.Reference:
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


def build(doc: dict, dtype=jnp.float64) -> Setup:
    """The pytrees of a validated scenario, in ``dtype``."""
    f = lambda v: jnp.asarray(v, dtype)
    veh = values(doc, "vehicle")
    vehicle = Vehicle(
        mass=f(veh["mass"]),
        inertia=_vec(veh["inertia"], dtype),
        gravity=f(veh["gravity"]),
        max_thrust=f(veh["max_thrust"]),
        max_torque=_vec(veh["max_torque"], dtype),
    )
    truth = truth_model.TruthModel(
        mass=_signal(values(doc, "truth.mass"), dtype), inertia=_per_axis_signals(values(doc, "truth.inertia"), dtype)
    )
    force, torque = (values(doc, f"disturbance.{part}") for part in ("force", "torque"))
    disturbance = None
    if (force["kind"], torque["kind"]) != ("none", "none"):
        disturbance = disturbances.Disturbance(
            force=_per_axis_signals(force, dtype), torque=_per_axis_signals(torque, dtype)
        )
    noise = values(doc, "sensors")
    sigmas = (
        noise["position_sigma"],
        noise["velocity_sigma"],
        math.radians(noise["attitude_sigma_deg"]),
        noise["rate_sigma"],
    )
    sensor_noise = None
    if any(sigma > 0.0 for sigma in sigmas):
        sensor_noise = sensors.SensorNoise(*(f(sigma) for sigma in sigmas), key=jax.random.PRNGKey(noise["seed"]))
    reference = _reference(values(doc, "reference"), dtype)
    rotor_model = _rotors(values(doc, "vehicle.rotors"), dtype)

    law = laws.LAWS[values(doc, "controller")["kind"]]
    controller, gains = law.build(lambda section: values(doc, section), vehicle, dtype)

    integ, div, met, out = (values(doc, s) for s in ("integration", "divergence", "metrics", "output"))
    substeps = int(round(integ["control_dt"] / integ["dt"])) if integ["mode"] == "sampled" else 1
    delay_steps = int(round(integ["delay"] / integ["control_dt"])) if integ["mode"] == "sampled" else 0
    config = SimConfig(
        dt=integ["dt"],
        duration=integ["duration"],
        integrator=integ["method"],
        mode=integ["mode"],
        control_substeps=substeps,
        delay_steps=delay_steps,
        mixer_smoothing=values(doc, "vehicle.rotors").get("smoothing", 0.0),
        log_every=out["log_every"] if out["trajectory"] else 0,
        metrics_window=met["window"],
        settle_time=met["settle_time"],
        max_position_error=div["max_position_error"],
        max_speed=div["max_speed"],
        max_rate=div["max_rate"],
    )

    init = values(doc, "initial")
    if init["quaternion"] is not None:
        q0 = quat.normalize(quat.Quaternion(*(f(c) for c in init["quaternion"])))
    else:
        q0 = quat.from_axis_angle(_vec(init["attitude_axis"], dtype), f(math.radians(init["attitude_angle_deg"])))
    start = trajectories.position(reference, f(0.0))
    x0 = PlantState(
        pos=start + _vec(init["position_error"], dtype),
        vel=_vec(init["velocity"], dtype),
        quat=q0,
        omega=_vec(init["omega"], dtype),
    )
    if rotor_model is not None:  # the rotors start at the nominal hover speed
        hover = jnp.clip(
            rotors.hover_speed(rotor_model, vehicle.mass, vehicle.gravity), rotor_model.speed_min, rotor_model.speed_max
        )
        x0 = x0._replace(rotor_speed=jnp.full(4, hover, dtype))
    return Setup(
        controller, config, gains, Plant(vehicle, truth, disturbance, sensor_noise, rotor_model), reference, x0
    )


def own_run(doc: dict, dtype) -> tuple:
    """The logged run of a validated scenario with its own gains and initial state:
    ``(trajectory, metrics)``, each a dict of NumPy arrays (``rollout.Trajectory``, ``metrics.Metrics``;
    ``metrics.named_arrays``: nested fields by dotted names, ``estimates_final.psi_hat``)."""
    setup = build(doc, dtype)
    result = jax.jit(rollout, static_argnums=(0, 1))(
        setup.controller, setup.config, setup.gains, setup.plant, setup.reference, setup.x0
    )
    return metrics_lib.named_arrays(result.trajectory), metrics_lib.named_arrays(result.metrics)
