"""The scenario sections whose keys depend on their ``kind``: section -> {kind: {key: Key}}.

``[truth.mass]`` and ``[truth.inertia]`` are relative profiles of the true mass and inertia about the
nominal ones, ``[disturbance.force]`` ({I}) and ``[disturbance.torque]`` ({B}) external disturbances,
``[reference]`` the trajectory to follow and ``[vehicle.rotors]`` the rotor model (none: the
controller's thrust and torque act directly).
"""

from __future__ import annotations

from jaxquad.config.keys import Key, dataclass_defaults, nonnegative, positive, seed
from jaxquad.sim.rollout import SimConfig

__all__ = ["AXES", "KINDED", "REFERENCE_KINDS"]

_RISE = "rise time of a C1 smoothstep (0: a hard step)"
AXES = ("x", "y", "z")  # the knot lists of a per-axis kind "knots"


def _knot_keys(lists: dict) -> dict:
    """Kind ``knots``: values at equally spaced times from ``start`` to ``end``, smoothstep-joined
    (``plant.signals.knots``: C1, bounded by its knots); ``lists``: {key: Key} of the knot values."""
    return {
        **lists,
        "start": nonnegative("float", 0.0, "s", "time of the first knot"),
        "end": nonnegative("float", 0.0, "s", "time of the last knot (> start with 2 knots or more)"),
    }


def _profile_keys(vector: bool) -> dict:
    """Kinds of a relative profile 1 + x(t) of a true parameter: scalar (mass) or per axis (inertia)."""
    kind = "vec3" if vector else "float"
    return {
        "constant": {},
        "sinusoid": {
            "amplitude": Key(kind, 0.0, "-", "relative amplitude a of 1 + a sin(w t + phase)", low=-1.0, high=1.0),
            "frequency": nonnegative(kind, 0.0, "rad/s", "angular frequency w"),
            "phase": Key(kind, 0.0, "rad", "phase"),
        },
        "step": {
            "time": nonnegative(kind, 0.0, "s", "time of the step"),
            "size": Key(kind, 0.0, "-", "relative change (0.2: +20 %)", low=-1.0),
            "rise": nonnegative(kind, 0.0, "s", _RISE),
        },
        "random_walk": {
            "sigma": nonnegative(kind, 0.0, "1/sqrt(s)", "relative random-walk intensity, Var ~ sigma^2 t"),
            "horizon": positive(
                100.0, "s", "length over which the walk's expansion is exact (at least integration.duration)"
            ),
            "seed": seed(0, "PRNG seed of the walk"),
        },
        "knots": _knot_keys(
            {axis: Key("list", [0.0], "-", f"relative variation at each knot, axis {axis}", low=-1.0) for axis in AXES}
            if vector
            else {"values": Key("list", [0.0], "-", "relative variation at each knot", low=-1.0)}
        ),
    }


def _disturbance_keys(unit: str, frame: str) -> dict:
    """Kinds of an external disturbance in ``unit``, given in ``frame``, per axis."""

    def vec(default, doc, **kw):
        return Key("vec3", default, unit, doc, **kw)

    return {
        "none": {},
        "constant": {"value": vec(0.0, f"constant value in {frame}")},
        "sinusoid": {
            "offset": vec(0.0, "offset c of c + a sin(w t + phase)"),
            "amplitude": vec(0.0, "amplitude a"),
            "frequency": nonnegative("vec3", 0.0, "rad/s", "angular frequency w"),
            "phase": Key("vec3", 0.0, "rad", "phase"),
        },
        "step": {
            "time": nonnegative("vec3", 0.0, "s", "time of the step"),
            "size": vec(0.0, "size of the step"),
            "rise": nonnegative("vec3", 0.0, "s", _RISE),
        },
        "gust": {
            "mean": vec(0.0, f"steady part in {frame}"),
            "sigma": vec(0.0, "standard deviation of the gust (Dryden spectrum)", low=0.0, open_low=False),
            "correlation_time": positive(1.0, "s", "correlation time tau = L/V of the first-order spectrum"),
            "seed": seed(0, "PRNG seed of the gust"),
        },
        "knots": _knot_keys(
            {axis: Key("list", [0.0], unit, f"value at each knot, axis {axis} of {frame}") for axis in AXES}
        ),
    }


_ROTOR_KEYS = {
    "arm_length": positive(0.1, "m", "distance of each rotor from the centre of mass"),
    "k_f": positive(1e-5, "N/(rad/s)^2", "thrust coefficient: f = k_f w^2 per rotor"),
    "k_m": positive(1e-7, "N m/(rad/s)^2", "drag-torque coefficient: k_m w^2 per rotor about z_B"),
    "time_constant": positive(0.02, "s", "first-order motor time constant"),
    "speed_min": nonnegative("float", 0.0, "rad/s", "lowest rotor speed"),
    "speed_max": positive(1000.0, "rad/s", "highest rotor speed (> speed_min)"),
    "k_f_linear": Key(
        "float", 0.0, "N/(rad/s)", "linear term of the thrust curve f = k_f w^2 + k_f_linear w (0: none)"
    ),
    "k_m_linear": Key(
        "float", 0.0, "N m/(rad/s)", "linear term of the drag-torque curve k_m w^2 + k_m_linear w (0: none)"
    ),
    "rise": Key(
        "vec2",
        None,
        "1/s, 1/rad",
        "motor speeding up (w_c > w): (a, b) of dw/dt = a (w_c - w) + b (w_c^2 - w^2); with fall, in place of "
        "time_constant (default: none, the first-order motor)",
        low=0.0,
        open_low=False,
    ),
    "fall": Key(
        "vec2",
        None,
        "1/s, 1/rad",
        "motor slowing down (w_c <= w): (a, b) of the same law; given with rise",
        low=0.0,
        open_low=False,
    ),
    "inertia": nonnegative(
        "float", 0.0, "kg m^2", "inertia of one rotor about its axis: its gyroscopic and spin-up torques (0: none)"
    ),
    "drag": nonnegative("vec3", 0.0, "N/(m/s)", "linear drag per body axis, f = -R diag(drag) R^T v (0: none)"),
    "smoothing": nonnegative(
        "float",
        dataclass_defaults(SimConfig)["mixer_smoothing"],
        "-",
        "width of the smooth mixer's soft limits, in units of the rotor thrust "
        "range, for gradients through saturation (0: the hard mixer; keep it <= 0.1)",
        high=1.0,
    ),
}

_YAW = {
    "yaw": Key("float", 0.0, "rad", "constant yaw offset psi0"),
    "yaw_rate": Key("float", 0.0, "rad/s", "yaw rate"),
    "yaw_amplitude": Key("float", 0.0, "rad", "yaw oscillation amplitude"),
    "yaw_frequency": nonnegative("float", 0.0, "rad/s", "yaw oscillation angular frequency"),
    "yaw_phase": Key("float", 0.0, "rad", "yaw oscillation phase"),
}

_CENTER = Key("vec3", [0.0, 0.0, -3.0], "m", "centre in {I} (NED: z < 0 is above ground)")
_RADIUS = positive(2.0, "m", "radius")
_RATE = positive(0.5, "rad/s", "angular rate along the curve")

# Reference kinds and their keys, less the yaw keys every kind takes.
REFERENCE_KINDS = {
    "paper": {},
    "setpoint": {"position": Key("vec3", [0.0, 0.0, -3.0], "m", "hover point in {I}")},
    "circle": {"center": _CENTER, "radius": _RADIUS, "angular_rate": _RATE},
    "helix": {
        "center": _CENTER,
        "radius": _RADIUS,
        "angular_rate": _RATE,
        "climb_rate": Key("float", -0.1, "m/s", "vertical drift along +z (negative climbs)"),
    },
    "figure8": {
        "center": _CENTER,
        "size": Key("vec2", [3.0, 1.5], "m", "half-widths (a, b) of [a sin wt, b sin 2wt]"),
        "angular_rate": _RATE,
    },
    "lissajous": {
        "center": _CENTER,
        "amplitude": Key("vec3", [3.0, 1.5, 0.0], "m", "amplitudes A"),
        "frequency": nonnegative("vec3", [0.3, 0.6, 0.0], "rad/s", "angular frequencies"),
        "phase": Key("vec3", 0.0, "rad", "phases"),
    },
}

KINDED = {
    "truth.mass": _profile_keys(vector=False),
    "truth.inertia": _profile_keys(vector=True),
    "reference": {kind: {**keys, **_YAW} for kind, keys in REFERENCE_KINDS.items()},
    "disturbance.force": _disturbance_keys("N", "{I}"),
    "disturbance.torque": _disturbance_keys("N m", "{B}"),
    "vehicle.rotors": {"none": {}, "x": _ROTOR_KEYS, "plus": _ROTOR_KEYS},
}
