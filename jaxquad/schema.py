"""The scenario file's keys: type, unit, default and accepted values, stated once.

``scenario.py`` validates against this table, and the README's scenario-file reference is
generated from it (``python -m jaxquad.schema``), so the reference cannot drift from the code. Sections with a
``kind`` key accept the keys of the chosen kind only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional

__all__ = ["Key", "SECTIONS", "KINDED", "markdown"]

INF = math.inf


@dataclass(frozen=True)
class Key:
    """One key: ``type`` in float | int | bool | str | vec2 | vec3 | vec4 | choice; ``low``/``high``
    bounds (``open_low``: strictly greater); ``choices`` for choice; ``allow_inf`` lets +inf pass."""

    type: str
    default: Any
    unit: str
    doc: str
    low: Optional[float] = None
    high: Optional[float] = None
    open_low: bool = True
    choices: tuple = ()
    allow_inf: bool = False

    def accepted(self) -> str:
        """What the key accepts, in words (used by error messages and the docs)."""
        if self.type == "choice":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.type == "bool":
            return "true or false"
        if self.type == "str":
            return "a string"
        what = {"float": "a finite number", "int": "an integer", "vec2": "2 finite numbers",
                "vec3": "a finite number or 3 of them", "vec4": "4 finite numbers"}[self.type]
        bounds = []
        if self.low is not None:
            bounds.append(("> " if self.open_low else ">= ") + f"{self.low:g}")
        if self.high is not None:
            bounds.append(f"<= {self.high:g}")
        text = what + (" " + " and ".join(bounds) if bounds else "")
        return text + (" (inf allowed)" if self.allow_inf else "")


def _positive(default, unit, doc, **kw):
    return Key("float", default, unit, doc, low=0.0, **kw)


def _profile_keys(vector: bool):
    kind = "vec3" if vector else "float"
    return {
        "constant": {},
        "sinusoid": {
            "amplitude": Key(kind, 0.0, "-", "relative amplitude a of 1 + a sin(w t + phase)", low=-1.0, high=1.0),
            "frequency": Key(kind, 0.0, "rad/s", "angular frequency w", low=0.0, open_low=False),
            "phase": Key(kind, 0.0, "rad", "phase"),
        },
        "step": {
            "time": Key(kind, 0.0, "s", "time of the step", low=0.0, open_low=False),
            "size": Key(kind, 0.0, "-", "relative change (0.2: +20 %)", low=-1.0),
            "rise": Key(kind, 0.0, "s", "rise time of a C1 smoothstep (0: a hard step)", low=0.0, open_low=False),
        },
        "random_walk": {
            "sigma": Key(kind, 0.0, "1/sqrt(s)", "relative random-walk intensity, Var ~ sigma^2 t", low=0.0,
                         open_low=False),
            "horizon": _positive(100.0, "s", "length over which the walk's expansion is exact"),
            "seed": Key("int", 0, "-", "PRNG seed of the walk", low=0, open_low=False),
        },
    }


def _disturbance_keys(unit: str, frame: str):
    vec = lambda default, doc, **kw: Key("vec3", default, unit, doc, **kw)  # noqa: E731
    return {
        "none": {},
        "constant": {"value": vec(0.0, f"constant value in {frame}")},
        "sinusoid": {
            "offset": vec(0.0, "offset c of c + a sin(w t + phase)"),
            "amplitude": vec(0.0, "amplitude a"),
            "frequency": Key("vec3", 0.0, "rad/s", "angular frequency w", low=0.0, open_low=False),
            "phase": Key("vec3", 0.0, "rad", "phase"),
        },
        "step": {
            "time": Key("vec3", 0.0, "s", "time of the step", low=0.0, open_low=False),
            "size": vec(0.0, "size of the step"),
            "rise": Key("vec3", 0.0, "s", "rise time of a C1 smoothstep (0: a hard step)", low=0.0, open_low=False),
        },
        "gust": {
            "mean": vec(0.0, f"steady part in {frame}"),
            "sigma": vec(0.0, "standard deviation of the gust (Dryden spectrum)", low=0.0, open_low=False),
            "correlation_time": _positive(1.0, "s", "correlation time tau = L/V of the first-order spectrum"),
            "seed": Key("int", 0, "-", "PRNG seed of the gust", low=0, open_low=False),
        },
    }


_YAW = {
    "yaw": Key("float", 0.0, "rad", "constant yaw offset psi0"),
    "yaw_rate": Key("float", 0.0, "rad/s", "yaw rate"),
    "yaw_amplitude": Key("float", 0.0, "rad", "yaw oscillation amplitude"),
    "yaw_frequency": Key("float", 0.0, "rad/s", "yaw oscillation angular frequency", low=0.0, open_low=False),
    "yaw_phase": Key("float", 0.0, "rad", "yaw oscillation phase"),
}

_CENTER = Key("vec3", [0.0, 0.0, -3.0], "m", "centre in {I} (NED: z < 0 is above ground)")
_RATE = _positive(0.5, "rad/s", "angular rate along the curve")

REFERENCE_KINDS = {
    "paper": {},
    "setpoint": {"position": Key("vec3", [0.0, 0.0, -3.0], "m", "hover point in {I}")},
    "circle": {"center": _CENTER, "radius": _positive(2.0, "m", "radius"), "angular_rate": _RATE},
    "helix": {"center": _CENTER, "radius": _positive(2.0, "m", "radius"), "angular_rate": _RATE,
              "climb_rate": Key("float", -0.1, "m/s", "vertical drift along +z (negative climbs)")},
    "figure8": {"center": _CENTER, "size": Key("vec2", [3.0, 1.5], "m", "half-widths (a, b) of [a sin wt, b sin 2wt]"),
                "angular_rate": _RATE},
    "lissajous": {"center": _CENTER, "amplitude": Key("vec3", [3.0, 1.5, 0.0], "m", "amplitudes A"),
                  "frequency": Key("vec3", [0.3, 0.6, 0.0], "rad/s", "angular frequencies", low=0.0, open_low=False),
                  "phase": Key("vec3", 0.0, "rad", "phases")},
}

SECTIONS = {
    "": {"name": Key("str", "paper", "-", "scenario name, shown in outputs")},
    "vehicle": {
        "mass": _positive(3.5, "kg", "nominal mass m0 (the controller's model)"),
        "inertia": Key("vec3", [2.0, 2.0, 3.5], "kg m^2", "nominal principal inertia diag J0", low=0.0),
        "gravity": _positive(9.8, "m/s^2", "gravitational acceleration g"),
        "max_thrust": _positive(INF, "N", "thrust limit (inf: none)", allow_inf=True),
        "max_torque": Key("vec3", INF, "N m", "per-axis torque limit (inf: none)", low=0.0, allow_inf=True),
    },
    "initial": {
        "position_error": Key("vec3", [-4.0, 3.0, 2.5], "m", "p(0) - p_d(0) in {I}"),
        "velocity": Key("vec3", [1.0, -1.0, 0.5], "m/s", "v(0) in {I}"),
        "attitude_axis": Key("vec3", [1.0, -0.6, 0.8], "-", "axis of the initial rotation (normalised)"),
        "attitude_angle_deg": Key("float", 100.0, "deg", "angle of the initial rotation"),
        "quaternion": Key("vec4", None, "-", "Q(0), scalar first; replaces axis and angle when given"),
        "omega": Key("vec3", [0.5, -0.8, 0.4], "rad/s", "body rate w(0) in {B}"),
    },
    "controller": {"kind": Key("choice", "qabc_qasmc", "-", "control law", choices=("qabc_qasmc",))},
    "controller.position": {
        "theta": Key("vec3", [0.8, 0.5, 0.4], "1/s", "backstepping gains theta", low=0.0),
        "eta": Key("vec3", 0.5, "1/(m^2 s)", "adaptation rates eta of psi_hat", low=0.0, open_low=False),
        "psi_hat0": Key("vec3", 2.0, "1/s", "initial adaptive gain psi_hat(0)", low=0.0, open_low=False),
        "law": Key("choice", "backstepping", "-", "outer law: exact backstepping or eq19 as printed",
                   choices=("backstepping", "paper")),
        "attitude_command": Key("choice", "corrected", "-", "thrust/attitude map: corrected or eq23/24 as printed",
                                choices=("corrected", "paper")),
        "max_tilt_deg": Key("float", 80.0, "deg", "singularity guard: largest commanded tilt", low=0.0, high=89.0),
        "vertical_margin": _positive(0.5, "m/s^2", "singularity guard: F_z is kept below g - margin"),
    },
    "controller.attitude": {
        "gamma1": _positive(10.0, "rad/s", "surface weight gamma1"),
        "c1": _positive(3.0, "-", "numerator of the fractional power c = c1/c2 < 1"),
        "c2": _positive(5.0, "-", "denominator of c = c1/c2"),
        "mu1": _positive(10.0, "N m s/rad", "linear surface feedback mu1"),
        "lambda": _positive(0.2, "N m/rad", "adaptation rate lambda of Lambda_hat"),
        "Lambda_hat0": Key("vec3", 1.0, "N m", "initial switching gain Lambda_hat(0)", low=0.0, open_low=False),
        "eps": Key("float", 0.01, "-", "threshold epsilon of the fractional power", low=0.0, high=1.0),
        "phi": _positive(0.05, "rad/s", "boundary-layer width of the switching surrogate"),
        "switching": Key("choice", "boundary_layer", "-", "sw(s): clip(s/phi), tanh(s/phi) or sign",
                         choices=("boundary_layer", "tanh", "sign")),
        "surface": Key("choice", "corrected", "-", "attitude error and surface: corrected or eq25-34 as printed",
                       choices=("corrected", "paper")),
        "rho_patch": Key("choice", "c1", "-", "rho inside eps: C1 patch or eq33 as printed (rho = x)",
                         choices=("c1", "paper")),
    },
    "integration": {
        "method": Key("choice", "rk4", "-", "integrator", choices=("rk4", "euler")),
        "mode": Key("choice", "continuous", "-", "controller at every stage, or sampled with zero-order hold",
                    choices=("continuous", "sampled")),
        "dt": _positive(0.001, "s", "plant integration step"),
        "duration": _positive(100.0, "s", "simulated time, a multiple of dt"),
        "control_dt": _positive(0.001, "s", "controller period in sampled mode, a multiple of dt"),
    },
    "divergence": {
        "max_position_error": _positive(100.0, "m", "a sample is diverged past this ||p - p_d||"),
        "max_speed": _positive(30.0, "m/s", "... or past this ||v||"),
        "max_rate": _positive(15.0, "rad/s", "... or past this ||w|| (15 rad/s = 860 deg/s)"),
    },
    "metrics": {
        "window": _positive(10.0, "s", "final evaluation window (<= duration)"),
        "settle_time": Key("float", 20.0, "s", "start of the settled phase for the max position error", low=0.0,
                           open_low=False),
    },
    "sensors": {
        "position_sigma": Key("float", 0.0, "m", "std of the position error the controller sees, per axis", low=0.0,
                              open_low=False),
        "velocity_sigma": Key("float", 0.0, "m/s", "std of the velocity error, per axis", low=0.0, open_low=False),
        "attitude_sigma_deg": Key("float", 0.0, "deg", "std of the attitude error, per body axis", low=0.0,
                                  open_low=False),
        "rate_sigma": Key("float", 0.0, "rad/s", "std of the body-rate error, per axis", low=0.0, open_low=False),
        "seed": Key("int", 0, "-", "PRNG seed of the measurement errors (a new draw every step)", low=0,
                    open_low=False),
    },
    "output": {
        "dir": Key("str", "runs/paper", "-", "output directory of `jaxquad simulate`"),
        "trajectory": Key("bool", True, "-", "write trajectory.npz"),
        "figures": Key("bool", True, "-", "write the figures"),
        "log_every": Key("int", 1, "steps", "record every k-th step in the trajectory", low=1, open_low=False),
    },
}

# Sections whose keys depend on their "kind": section -> {kind: {key: Key}}.
KINDED = {
    "truth.mass": _profile_keys(vector=False),
    "truth.inertia": _profile_keys(vector=True),
    "reference": {kind: {**keys, **_YAW} for kind, keys in REFERENCE_KINDS.items()},
    "disturbance.force": _disturbance_keys("N", "{I}"),
    "disturbance.torque": _disturbance_keys("N m", "{B}"),
}


def _row(name, key: Key):
    if key.default is None or isinstance(key.default, bool):
        default = str(key.default).lower()  # none, true, false
    else:
        default = repr(key.default) if isinstance(key.default, str) else str(key.default)
    return f"| `{name}` | {key.unit} | {default} | {key.accepted()} | {key.doc} |"


def markdown() -> str:
    """The scenario-file reference in Markdown (the README's section of that name)."""
    lines = [
             "A scenario is a TOML file. Every key is optional: missing keys take the built-in \"paper\" scenario's",
             "value (`jaxquad/scenarios/paper.toml`). `--set section.key=value` overrides one key from the command",
             "line. Unknown keys, wrong types and out-of-range values are errors that name the key. Sections with a",
             "`kind` accept the keys of that kind only; changing the kind drops the other kind's keys.",
             "This reference is generated by `python -m jaxquad.schema`.", ""]
    header = ["| key | unit | default | accepted | meaning |", "|---|---|---|---|---|"]
    for section, keys in SECTIONS.items():
        lines += [f"#### `[{section}]`" if section else "#### top level", ""] + header
        lines += [_row(name, key) for name, key in keys.items()] + [""]
    for section, kinds in KINDED.items():
        lines += [f"#### `[{section}]`", "", f"`kind`: one of {', '.join(repr(k) for k in kinds)}.", ""]
        for kind, keys in kinds.items():
            lines += [f"kind = {kind!r}:", ""]
            lines += (header + [_row(name, key) for name, key in keys.items()]) if keys else ["no further keys"]
            lines += [""]
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown())
