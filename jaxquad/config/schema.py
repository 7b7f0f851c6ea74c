"""The scenario file's keys: type, unit, default and accepted values, stated once.

``scenario.py`` validates against this table, and the README's scenario-file reference is
generated from it (``python -m jaxquad.config.schema``), so the reference cannot drift from the code. Sections with a
``kind`` key accept the keys of the chosen kind only.

The ``[montecarlo]`` section holds the settings of a Monte Carlo study and, in the sub-sections
``montecarlo.<group>.<parameter>`` (``DISPERSED``), one distribution per dispersed parameter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

__all__ = [
    "DISPERSED",
    "DISTRIBUTIONS",
    "KINDED",
    "KIND_DEFAULTS",
    "LAW_SECTIONS",
    "OFFSET_GROUPS",
    "RANKING_METRICS",
    "SECTIONS",
    "TUNABLE",
    "Key",
    "markdown",
]

INF = math.inf


@dataclass(frozen=True)
class Key:
    """One key: ``type`` in float | int | bool | str | vec2 | vec3 | vec4 | list | choice; ``low``/``high``
    bounds (``open_low``: strictly greater); ``choices`` for choice; ``allow_inf`` lets +inf pass;
    ``required``: the key has no default and must be given (distribution parameters)."""

    type: str
    default: Any
    unit: str
    doc: str
    low: float | None = None
    high: float | None = None
    open_low: bool = True
    choices: tuple = ()
    allow_inf: bool = False
    required: bool = False

    def accepted(self) -> str:
        """What the key accepts, in words (used by error messages and the docs)."""
        if self.type == "choice":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        if self.type == "bool":
            return "true or false"
        if self.type == "str":
            return "a string"
        what = {
            "float": "a finite number",
            "int": "an integer",
            "vec2": "2 finite numbers",
            "vec3": "a finite number or 3 of them",
            "vec4": "4 finite numbers",
            "list": "a non-empty list of finite numbers",
        }[self.type]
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
            "sigma": Key(
                kind, 0.0, "1/sqrt(s)", "relative random-walk intensity, Var ~ sigma^2 t", low=0.0, open_low=False
            ),
            "horizon": _positive(100.0, "s", "length over which the walk's expansion is exact"),
            "seed": Key("int", 0, "-", "PRNG seed of the walk", low=0, open_low=False),
        },
    }


def _disturbance_keys(unit: str, frame: str):
    vec = lambda default, doc, **kw: Key("vec3", default, unit, doc, **kw)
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


_ROTOR_KEYS = {
    "arm_length": _positive(0.1, "m", "distance of each rotor from the centre of mass"),
    "k_f": _positive(1e-5, "N/(rad/s)^2", "thrust coefficient: f = k_f w^2 per rotor"),
    "k_m": _positive(1e-7, "N m/(rad/s)^2", "drag-torque coefficient: k_m w^2 per rotor about z_B"),
    "time_constant": _positive(0.02, "s", "first-order motor time constant"),
    "speed_min": Key("float", 0.0, "rad/s", "lowest rotor speed", low=0.0, open_low=False),
    "speed_max": _positive(1000.0, "rad/s", "highest rotor speed (> speed_min)"),
    "smoothing": Key(
        "float",
        0.0,
        "-",
        "width of the smooth mixer's soft limits, in units of the rotor thrust "
        "range, for gradients through saturation (0: the hard mixer; keep it <= 0.1)",
        low=0.0,
        open_low=False,
        high=1.0,
    ),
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
    "helix": {
        "center": _CENTER,
        "radius": _positive(2.0, "m", "radius"),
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
        "frequency": Key("vec3", [0.3, 0.6, 0.0], "rad/s", "angular frequencies", low=0.0, open_low=False),
        "phase": Key("vec3", 0.0, "rad", "phases"),
    },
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
    "controller": {
        "kind": Key(
            "choice",
            "qabc_qasmc",
            "-",
            "control law: the paper's quaternion cascade, the "
            "Euler-angle FTSMC baseline, the SE(3) geometric controller or a cascaded PID",
            choices=("qabc_qasmc", "euler_fts", "se3", "pid"),
        )
    },
    "controller.position": {
        "theta": Key("vec3", [0.8, 0.5, 0.4], "1/s", "backstepping gains theta", low=0.0),
        "eta": Key("vec3", 0.5, "1/(m^2 s)", "adaptation rates eta of psi_hat", low=0.0, open_low=False),
        "psi_hat0": Key("vec3", 2.0, "1/s", "initial adaptive gain psi_hat(0)", low=0.0, open_low=False),
        "law": Key(
            "choice",
            "backstepping",
            "-",
            "outer law: exact backstepping or eq19 as printed",
            choices=("backstepping", "paper"),
        ),
        "attitude_command": Key(
            "choice",
            "corrected",
            "-",
            "thrust/attitude map: corrected or eq23/24 as printed",
            choices=("corrected", "paper"),
        ),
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
        "switching": Key(
            "choice",
            "boundary_layer",
            "-",
            "sw(s): clip(s/phi), tanh(s/phi) or sign",
            choices=("boundary_layer", "tanh", "sign"),
        ),
        "surface": Key(
            "choice",
            "corrected",
            "-",
            "attitude error and surface: corrected or eq25-34 as printed",
            choices=("corrected", "paper"),
        ),
        "rho_patch": Key(
            "choice", "c1", "-", "rho inside eps: C1 patch or eq33 as printed (rho = x)", choices=("c1", "paper")
        ),
    },
    "controller.euler": {
        "alpha": Key("vec3", 5.0, "1/s", "euler_fts: linear weight alpha of the Euler-angle error in s", low=0.0),
        "beta": Key(
            "vec3",
            3.0,
            "rad^(1-gamma)/s",
            "euler_fts: fast-terminal weight beta of sig(e)^gamma in s",
            low=0.0,
            open_low=False,
        ),
        "gamma": Key("float", 0.6, "-", "euler_fts: fast-terminal power gamma", low=0.0, high=0.999),
        "k_s": Key("vec3", 5.0, "1/s", "euler_fts: linear reaching gain k_s", low=0.0),
        "rho": Key("vec3", 1.0, "1/s^2", "euler_fts: adaptation rate rho of k_hat", low=0.0, open_low=False),
        "k_hat0": Key("vec3", 0.5, "rad/s^2", "euler_fts: initial switching gain k_hat(0)", low=0.0, open_low=False),
        "width": _positive(0.05, "rad/s", "euler_fts: boundary-layer width of the switching surrogate"),
        "threshold": Key("float", 0.01, "rad", "euler_fts: threshold eps of the fractional power", low=0.0, high=1.0),
        "switching": Key(
            "choice",
            "boundary_layer",
            "-",
            "euler_fts: sw(s): clip(s/width), tanh(s/width) or sign",
            choices=("boundary_layer", "tanh", "sign"),
        ),
    },
    "controller.se3": {
        "k_x": Key("vec3", 21.875, "N/m", "se3: position gain k_x (m0 wn^2, wn = 2.5 rad/s)", low=0.0),
        "k_v": Key("vec3", 15.75, "N s/m", "se3: velocity gain k_v (2 zeta m0 wn, zeta = 0.9)", low=0.0),
        "k_R": Key("vec3", [128.0, 128.0, 224.0], "N m/rad", "se3: attitude gain k_R (J0 wa^2, wa = 8 rad/s)", low=0.0),
        "k_omega": Key(
            "vec3",
            [28.8, 28.8, 50.4],
            "N m s/rad",
            "se3: body-rate gain k_omega (2 zeta_a J0 wa, zeta_a = 0.9)",
            low=0.0,
        ),
        "max_tilt_deg": Key("float", 80.0, "deg", "se3: singularity guard: largest commanded tilt", low=0.0, high=89.0),
        "vertical_margin": _positive(0.5, "m/s^2", "se3: singularity guard: F_z is kept below g - margin"),
    },
    "controller.pid": {
        "kp": Key(
            "vec3", 6.75, "1/s^2", "pid: position gain kp (poles at -1.5 rad/s: 3 x 1.5^2)", low=0.0, open_low=False
        ),
        "ki": Key("vec3", 3.375, "1/s^3", "pid: integral gain ki (1.5^3)", low=0.0, open_low=False),
        "kd": Key("vec3", 4.5, "1/s", "pid: velocity gain kd (3 x 1.5)", low=0.0, open_low=False),
        "k_att": Key("vec3", 6.0, "1/s", "pid: attitude gain k_att (rate setpoint per rad of error)", low=0.0),
        "k_rate": Key("vec3", 25.0, "1/s", "pid: body-rate gain k_rate (angular acceleration per rad/s)", low=0.0),
        "max_tilt_deg": Key("float", 80.0, "deg", "pid: singularity guard: largest commanded tilt", low=0.0, high=89.0),
        "vertical_margin": _positive(0.5, "m/s^2", "pid: singularity guard: F_z is kept below g - margin"),
    },
    "integration": {
        "method": Key("choice", "rk4", "-", "integrator", choices=("rk4", "euler")),
        "mode": Key(
            "choice",
            "continuous",
            "-",
            "controller at every stage, or sampled with zero-order hold",
            choices=("continuous", "sampled"),
        ),
        "dt": _positive(0.001, "s", "plant integration step"),
        "duration": _positive(100.0, "s", "simulated time, a multiple of dt"),
        "control_dt": _positive(0.001, "s", "controller period in sampled mode, a multiple of dt"),
        "delay": Key(
            "float",
            0.0,
            "s",
            "sampled mode: delay between computing a command and applying it, a multiple of control_dt",
            low=0.0,
            open_low=False,
        ),
    },
    "divergence": {
        "max_position_error": _positive(100.0, "m", "a sample is diverged past this ||p - p_d||"),
        "max_speed": _positive(30.0, "m/s", "... or past this ||v||"),
        "max_rate": _positive(15.0, "rad/s", "... or past this ||w|| (15 rad/s = 860 deg/s)"),
    },
    "metrics": {
        "window": _positive(10.0, "s", "final evaluation window (<= duration)"),
        "settle_time": Key(
            "float", 20.0, "s", "start of the settled phase for the max position error", low=0.0, open_low=False
        ),
    },
    "sensors": {
        "position_sigma": Key(
            "float", 0.0, "m", "std of the position error the controller sees, per axis", low=0.0, open_low=False
        ),
        "velocity_sigma": Key("float", 0.0, "m/s", "std of the velocity error, per axis", low=0.0, open_low=False),
        "attitude_sigma_deg": Key(
            "float", 0.0, "deg", "std of the attitude error, per body axis", low=0.0, open_low=False
        ),
        "rate_sigma": Key("float", 0.0, "rad/s", "std of the body-rate error, per axis", low=0.0, open_low=False),
        "seed": Key(
            "int", 0, "-", "PRNG seed of the measurement errors (a new draw every step)", low=0, open_low=False
        ),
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
    "vehicle.rotors": {"none": {}, "x": _ROTOR_KEYS, "plus": _ROTOR_KEYS},
}

# The sections of each law's gains and options (``controller.kind``).
LAW_SECTIONS = {
    "qabc_qasmc": ("controller.position", "controller.attitude"),
    "euler_fts": ("controller.position", "controller.euler"),
    "se3": ("controller.se3",),
    "pid": ("controller.pid",),
}
# Gains that `[tune.bounds]` can name (unique across laws): a key given there is tuned within
# [low, high] (high may be inf), when it is a gain of the scenario's controller.kind.
TUNABLE = {
    "theta": "controller.position",
    "eta": "controller.position",
    "psi_hat0": "controller.position",
    "gamma1": "controller.attitude",
    "mu1": "controller.attitude",
    "lambda": "controller.attitude",
    "Lambda_hat0": "controller.attitude",
    "eps": "controller.attitude",
    "phi": "controller.attitude",
    "power": "controller.attitude",
    **dict.fromkeys(("alpha", "beta", "gamma", "k_s", "rho", "k_hat0", "width", "threshold"), "controller.euler"),
    **dict.fromkeys(("k_x", "k_v", "k_R", "k_omega"), "controller.se3"),
    **dict.fromkeys(("kp", "ki", "kd", "k_att", "k_rate"), "controller.pid"),
}

# ------------------------------------------------------------------------------------------------
# Monte Carlo: the study's settings and one distribution per dispersed parameter.
# ------------------------------------------------------------------------------------------------

# Scalar metrics that can rank the worst samples (tests check each is a scalar field of metrics.Metrics).
RANKING_METRICS = (
    "pos_rms",
    "pos_rms_window",
    "pos_err_max_settled",
    "att_rms_deg",
    "att_rms_window_deg",
    "att_max_deg",
    "att_max_window_deg",
    "thrust_peak",
    "thrust_rms",
    "surface_flip_rate",
    "guard_fraction",
    "speed_peak",
    "rate_peak",
    "saturation_fraction",
)

SECTIONS["montecarlo"] = {
    "samples": Key("int", 100, "-", "number of samples N", low=1, open_low=False),
    "seed": Key("int", 0, "-", "PRNG seed; sample i is drawn from fold_in(key(seed), i)", low=0, open_low=False),
    "chunk_size": Key(
        "int", 1024, "samples", "samples per compiled batch; a multiple of the device count", low=1, open_low=False
    ),
    "record_every": _positive(
        0.5, "s", "interval of the per-sample error series; a multiple of the step that divides integration.duration"
    ),
    "worst": Key("int", 5, "-", "number of worst samples listed in summary.json and plotted", low=1, open_low=False),
    "rank_by": Key("choice", "pos_rms_window", "-", "metric that ranks the worst samples", choices=RANKING_METRICS),
    "dir": Key("str", "runs/montecarlo", "-", "output directory of `jaxquad montecarlo`"),
}


def _truth_parameters(kinds: dict) -> dict:
    return {
        "amplitude": kinds["sinusoid"]["amplitude"],
        "frequency": kinds["sinusoid"]["frequency"],
        "phase": kinds["sinusoid"]["phase"],
        "step_time": kinds["step"]["time"],
        "step_size": kinds["step"]["size"],
        "walk_sigma": kinds["random_walk"]["sigma"],
    }


# Dispersed parameters: group -> {parameter: Key giving its type, unit, meaning and accepted range}.
# A drawn value replaces the nominal one, except in OFFSET_GROUPS, where it is added to it.
DISPERSED = {
    "truth.mass": _truth_parameters(KINDED["truth.mass"]),
    "truth.inertia": _truth_parameters(KINDED["truth.inertia"]),
    "initial": {
        "position": Key("vec3", 0.0, "m", "offset added to p(0) in {I}"),
        "velocity": Key("vec3", 0.0, "m/s", "offset added to v(0) in {I}"),
        "omega": Key("vec3", 0.0, "rad/s", "offset added to w(0) in {B}"),
        "attitude_deg": Key(
            "float",
            0.0,
            "deg",
            "angle a of an extra rotation about a uniformly random body axis n: Q(0) <- Q(0) x [cos a/2, sin a/2 n]",
        ),
    },
    **{
        f"disturbance.{part}": {
            "offset": Key("vec3", 0.0, unit, f"constant {part} in {frame} (replaces the scenario's constant part)"),
            "gust_sigma": Key(
                "vec3",
                0.0,
                unit,
                "std of a Dryden gust (correlation time 1 s) drawn anew for every sample",
                low=0.0,
                open_low=False,
            ),
        }
        for part, unit, frame in (("force", "N", "{I}"), ("torque", "N m", "{B}"))
    },
    "controller.position": {k: SECTIONS["controller.position"][k] for k in ("theta", "eta", "psi_hat0")},
    "controller.attitude": {k: SECTIONS["controller.attitude"][k] for k in ("gamma1", "mu1", "lambda", "Lambda_hat0")},
    **{
        section: {k: SECTIONS[section][k] for k, s in TUNABLE.items() if s == section}
        for section in ("controller.euler", "controller.se3", "controller.pid")
    },
}
OFFSET_GROUPS = ("initial",)


# ------------------------------------------------------------------------------------------------
# Gain tuning (`jaxquad tune`): settings, the tuned gains' bounds, the samples and the objective.
# ------------------------------------------------------------------------------------------------


def _count(default, doc):
    return Key("int", default, "-", doc, low=1, open_low=False)


def _weight(default, unit, doc):
    return Key("float", default, unit, doc, low=0.0, open_low=False)


SECTIONS["tune"] = {
    "iterations": _count(60, "optimiser iterations"),
    "learning_rate": _positive(0.05, "-", "Adam's initial learning rate (in the unconstrained space), cosine-decayed"),
    "final_fraction": Key(
        "float",
        0.1,
        "-",
        "learning rate at the end, as a fraction of the initial one",
        low=0.0,
        open_low=False,
        high=1.0,
    ),
    "clip_norm": _positive(1.0, "-", "gradients are clipped to this global norm"),
    "gradient": Key(
        "choice",
        "auto",
        "-",
        "gradient mode: forward (one jvp per tuned component), reverse, or forward for at most 8 components",
        choices=("auto", "forward", "reverse"),
    ),
    "switching": Key(
        "choice",
        "tanh",
        "-",
        "smooth switching law flown while tuning (validation reports both it and controller.attitude.switching)",
        choices=("boundary_layer", "tanh"),
    ),
    "phi_start": Key(
        "float",
        None,
        "rad/s",
        "anneal phi geometrically from this to controller.attitude.phi over the iterations (default: no annealing)",
        low=0.0,
    ),
    "safeguard": Key(
        "bool",
        False,
        "-",
        "take back a step after which more training samples diverge, and halve "
        "the step size (stalls at a sample on the edge of divergence)",
    ),
    "validate_every": _count(10, "iterations between two validations (and the last one)"),
    "checkpoint_every": _count(5, "iterations between two checkpoints (and the last one)"),
    "dir": Key("str", "runs/tune", "-", "output directory of `jaxquad tune`"),
}
SECTIONS["tune.bounds"] = {
    name: Key(
        "vec2",
        None,
        SECTIONS[section][name].unit if name in SECTIONS[section] else "-",
        f"[low, high] of {section}.{name}" + (" (power = c1/c2)" if name == "power" else ""),
        low=0.0,
        open_low=False,
        allow_inf=True,
    )
    for name, section in TUNABLE.items()
}
SECTIONS["tune.train"] = {
    "samples": _count(64, "training samples, drawn from the [montecarlo] distributions"),
    "seed": Key("int", 1, "-", "PRNG seed of the training samples", low=0, open_low=False),
    "duration": _positive(30.0, "s", "training horizon"),
    "dt": _positive(None, "s", "integration step while training (default: integration.dt)"),
    "divergence_margin": Key(
        "float",
        1.0,
        "-",
        "training counts a sample as diverged past this fraction of the "
        "[divergence] bounds (a margin for the validation runs)",
        low=0.0,
        high=1.0,
    ),
}
SECTIONS["tune.validation"] = {
    "samples": _count(256, "validation samples, drawn from the [montecarlo] distributions"),
    "seed": Key(
        "int", 2, "-", "PRNG seed of the validation samples (must differ from tune.train.seed)", low=0, open_low=False
    ),
    "duration": _positive(None, "s", "validation horizon (default: integration.duration)"),
}
SECTIONS["tune.objective"] = {
    "position": _weight(1.0, "1/m", "weight of the position RMS"),
    "attitude": _weight(0.0, "1/deg", "weight of the attitude RMS"),
    "transient": _weight(0.0, "1/m", "weight of the whole run's position RMS (with window = final: the transient)"),
    "effort": _weight(0.0, "1/(N m)", "weight of the torque RMS norm"),
    "chattering": _weight(0.0, "s/(N m)", "weight of the torque total variation per second"),
    "limits": _weight(
        0.0,
        "-",
        "weight of the limit violations: the fractions of time the guard and an actuator "
        "limit acted, plus the peak body rate and the peak speed past rate_limit and speed_limit, "
        "relative to them",
    ),
    "rate_limit": _positive(10.0, "rad/s", "body rate that the limits term starts to penalise"),
    "speed_limit": _positive(20.0, "m/s", "speed that the limits term starts to penalise"),
    "divergence": _weight(10.0, "-", "cost added by a diverged sample"),
    "window": Key("choice", "final", "-", "score the final metrics window or the whole run", choices=("final", "run")),
    "aggregate": Key(
        "choice",
        "mean",
        "-",
        "mean over the samples, or cvar: the mean of the worst 1 - alpha",
        choices=("mean", "cvar"),
    ),
    "alpha": Key("float", 0.9, "-", "CVaR level, in [0, 1)", low=0.0, open_low=False, high=0.999),
}


def _distribution_keys(base: Key) -> dict:
    """Distribution kinds of one parameter: ``base`` gives the type, unit and range of its values."""

    def value(doc, required=True, type_=None):
        return Key(
            type_ or base.type,
            None,
            base.unit,
            doc,
            low=base.low,
            high=base.high,
            open_low=base.open_low,
            required=required,
        )

    return {
        "fixed": {},
        "uniform": {"low": value("lower bound"), "high": value("upper bound (>= low)")},
        "normal": {
            "mean": value("mean"),
            "std": Key(base.type, None, base.unit, "standard deviation", low=0.0, required=True),
            "low": value("truncation below (default: the parameter's range)", required=False),
            "high": value("truncation above, > low (default: the parameter's range)", required=False),
        },
        "choice": {
            "values": value("values to choose from (each component independently)", type_="list"),
            "weights": Key(
                "list", None, "-", "relative probabilities of the values (default: equal)", low=0.0, open_low=False
            ),
        },
    }


# Distribution kinds and what they draw (their keys: _distribution_keys).
DISTRIBUTIONS = {
    "fixed": "the scenario's value (not dispersed)",
    "uniform": "uniform on [low, high]",
    "normal": "normal, truncated to [low, high] and to the parameter's accepted range",
    "choice": "one of the values, with probabilities proportional to the weights",
}
KIND_DEFAULTS = {}  # section -> the kind it has when the file gives none
for _group, _parameters in DISPERSED.items():
    _parts = _group.split(".")
    for _depth in range(len(_parts)):
        SECTIONS.setdefault("montecarlo." + ".".join(_parts[: _depth + 1]), {})
    for _name, _base in _parameters.items():
        KINDED[f"montecarlo.{_group}.{_name}"] = _distribution_keys(_base)
        KIND_DEFAULTS[f"montecarlo.{_group}.{_name}"] = "fixed"


def _row(name, key: Key):
    if key.default is None or isinstance(key.default, bool):
        default = str(key.default).lower()  # none, true, false
    else:
        default = repr(key.default) if isinstance(key.default, str) else str(key.default)
    return f"| `{name}` | {key.unit} | {default} | {key.accepted()} | {key.doc} |"


def markdown() -> str:
    """The scenario-file reference in Markdown (the README's section of that name)."""
    lines = [
        'A scenario is a TOML file. Every key is optional: missing keys take the built-in "paper" scenario\'s',
        "value (`jaxquad/config/scenarios/paper.toml`). `--set section.key=value` overrides one key from the command",
        "line. Unknown keys, wrong types and out-of-range values are errors that name the key. Sections with a",
        "`kind` accept the keys of that kind only; changing the kind drops the other kind's keys.",
        "This reference is generated by `python -m jaxquad.config.schema`.",
        "",
    ]
    header = ["| key | unit | default | accepted | meaning |", "|---|---|---|---|---|"]
    for section, keys in SECTIONS.items():
        if section.startswith("montecarlo."):
            continue
        lines += [f"#### `[{section}]`" if section else "#### top level", ""] + header
        lines += [_row(name, key) for name, key in keys.items()] + [""]
    for section, kinds in KINDED.items():
        if section.startswith("montecarlo."):
            continue
        lines += [f"#### `[{section}]`", "", f"`kind`: one of {', '.join(repr(k) for k in kinds)}.", ""]
        for kind, keys in kinds.items():
            lines += [f"kind = {kind!r}:", ""]
            lines += (header + [_row(name, key) for name, key in keys.items()]) if keys else ["no further keys"]
            lines += [""]
    return "\n".join(lines + _dispersion_markdown())


def _dispersion_markdown() -> list:
    lines = [
        "#### `[montecarlo.<group>.<parameter>]`: dispersed parameters",
        "",
        "Each parameter below may be given a distribution, e.g. `[montecarlo.truth.mass.amplitude]` with",
        '`kind = "uniform"`, `low = 0.1`, `high = 0.3` (or the inline table',
        '`amplitude = { kind = "uniform", low = 0.1, high = 0.3 }` under `[montecarlo.truth.mass]`). A drawn',
        "value replaces the scenario's value, except in `[montecarlo.initial]`, where it is added to it. Vector",
        "parameters are drawn per component; their bounds take one number or three. A truth parameter of",
        "another kind than the scenario's adds that component (e.g. a step on top of the sinusoid); a drawn",
        "`walk_sigma` draws a new random walk for every sample over `integration.duration`.",
        "",
        "| parameter | unit | accepted values | meaning |",
        "|---|---|---|---|",
    ]
    for group, parameters in DISPERSED.items():
        for name, key in parameters.items():
            lines.append(f"| `{group}.{name}` | {key.unit} | {key.accepted()} | {key.doc} |")
    lines += [
        "",
        f"`kind`: one of {', '.join(repr(k) for k in DISTRIBUTIONS)} (default 'fixed'). Bounds, means and "
        "values must lie in the parameter's accepted range.",
        "",
        "| kind | keys | distribution |",
        "|---|---|---|",
    ]
    for kind, keys in _distribution_keys(Key("float", None, "", "")).items():
        names = ", ".join(f"`{name}`" + (" (required)" if key.required else "") for name, key in keys.items())
        lines.append(f"| `{kind}` | {names or 'none'} | {DISTRIBUTIONS[kind]} |")
    return lines + [""]


if __name__ == "__main__":
    print(markdown())
