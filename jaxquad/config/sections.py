"""The scenario sections with fixed keys: vehicle, initial state, controllers, integration, divergence,
metrics, sensors and output.

Each choice list and each default that the code defines is read from it, not written again: the
gains from the laws' declarations (``gain_keys.schema_keys``), the laws from ``laws.LAWS``, the
integrators from ``sim.integrators.INTEGRATORS``, the modes from ``sim.rollout.MODES``, the
controllers' options and their defaults from their option dataclasses, and the rollout's defaults
from ``sim.rollout.SimConfig``.
"""

from __future__ import annotations

import math

from jaxquad.config import limits
from jaxquad.config.files import OUTPUT_DIRS
from jaxquad.config.gain_keys import schema_keys
from jaxquad.config.keys import INF, Key, dataclass_defaults, nonnegative, positive, seed
from jaxquad.config.laws import LAWS
from jaxquad.controllers import euler_fts, euler_fts_gains, feedforward, qabc, qasmc, qasmc_gains
from jaxquad.math import smooth
from jaxquad.sim.integrators import INTEGRATORS
from jaxquad.sim.rollout import MODES, SimConfig

__all__ = ["SCENARIO_SECTIONS"]

_SIM = dataclass_defaults(SimConfig)
_POSITION = dataclass_defaults(qabc.PositionOptions)
_GUARD = dataclass_defaults(qabc.GuardOptions)
_ATTITUDE = dataclass_defaults(qasmc.AttitudeOptions)
_EULER = dataclass_defaults(euler_fts.EulerFTSOptions)


def _guard_keys(defaults: dict, law: str = "") -> dict:
    """The singularity guard's keys (``qabc.limit_virtual_control``); ``law``: the doc's prefix."""
    return {
        "max_tilt_deg": Key(
            "float",
            math.degrees(defaults["max_tilt"]),
            "deg",
            f"{law}singularity guard: largest commanded tilt",
            low=0.0,
            high=89.0,
        ),
        "vertical_margin": positive(
            defaults["vertical_margin"], "m/s^2", f"{law}singularity guard: F_z is kept below g - margin"
        ),
        "guard": Key(
            "choice",
            defaults["guard"],
            "-",
            f"{law}singularity guard: smooth (C2, so w_d and its rate stay continuous) or hard (clipped)",
            choices=qabc.GUARDS,
        ),
        "guard_width": positive(
            defaults["guard_width"], "m/s^2", f"{law}smooth singularity guard: band below each bound where it acts"
        ),
    }


def _switching_key(default: str, width: str, law: str = "") -> Key:
    return Key(
        "choice", default, "-", f"{law}sw(s): clip(s/{width}), tanh(s/{width}) or sign", choices=smooth.SWITCHING_KINDS
    )


_VEHICLE = {
    "mass": positive(3.5, "kg", "nominal mass m0 (the controller's model)"),
    "inertia": Key("vec3", [2.0, 2.0, 3.5], "kg m^2", "nominal principal inertia diag J0", low=0.0),
    "gravity": positive(9.8, "m/s^2", "gravitational acceleration g"),
    "max_thrust": positive(INF, "N", "thrust limit (inf: none)", allow_inf=True),
    "max_torque": Key("vec3", INF, "N m", "per-axis torque limit (inf: none)", low=0.0, allow_inf=True),
}

_INITIAL = {
    "position_error": Key("vec3", [-4.0, 3.0, 2.5], "m", "p(0) - p_d(0) in {I}"),
    "velocity": Key("vec3", [1.0, -1.0, 0.5], "m/s", "v(0) in {I}"),
    "attitude_axis": Key("vec3", [1.0, -0.6, 0.8], "-", "axis of the initial rotation (normalised)"),
    "attitude_angle_deg": Key("float", 100.0, "deg", "angle of the initial rotation"),
    "quaternion": Key("vec4", None, "-", "Q(0), scalar first; replaces axis and angle when given"),
    "omega": Key("vec3", [0.5, -0.8, 0.4], "rad/s", "body rate w(0) in {B}"),
}

_CONTROLLER = {
    "kind": Key(
        "choice",
        "qabc_qasmc",
        "-",
        "control law: the paper's quaternion cascade, the "
        "Euler-angle FTSMC baseline, the SE(3) geometric controller or a cascaded PID",
        choices=tuple(LAWS),
    )
}

_POSITION_LOOP = {
    **schema_keys("controller.position"),
    "law": Key(
        "choice", _POSITION["law"], "-", "outer law: exact backstepping or eq19 as printed", choices=qabc.OUTER_LAWS
    ),
    "attitude_command": Key(
        "choice",
        _POSITION["attitude_command"],
        "-",
        "thrust/attitude map: corrected or eq23/24 as printed",
        choices=qabc.ATTITUDE_COMMANDS,
    ),
    "feedforward": Key(
        "choice",
        _POSITION["feedforward"],
        "-",
        "derivatives of the attitude command: stage by stage, or nested jvps (the oracle)",
        choices=feedforward.METHODS,
    ),
    **_guard_keys(_POSITION),
}

_ATTITUDE_LOOP = {
    **schema_keys("controller.attitude"),
    "switching": _switching_key(_ATTITUDE["switching"], qasmc_gains.ATTITUDE.phi.key),
    "surface": Key(
        "choice",
        _ATTITUDE["surface"],
        "-",
        "attitude error and surface: corrected or eq25-34 as printed",
        choices=qasmc.SURFACES,
    ),
    "rho_patch": Key(
        "choice",
        _ATTITUDE["rho_patch"],
        "-",
        "rho inside eps: C1 patch or eq33 as printed (rho = x)",
        choices=qasmc.RHO_PATCHES,
    ),
}

_EULER_LOOP = {
    **schema_keys("controller.euler"),
    "switching": _switching_key(_EULER["switching"], euler_fts_gains.EULER.width.key, "euler_fts: "),
}

_SE3 = {**schema_keys("controller.se3"), **_guard_keys(_GUARD, "se3: ")}

_PID = {**schema_keys("controller.pid"), **_guard_keys(_GUARD, "pid: ")}

_INTEGRATION = {
    "method": Key("choice", _SIM["integrator"], "-", "integrator", choices=tuple(INTEGRATORS)),
    "mode": Key(
        "choice", _SIM["mode"], "-", "controller at every stage, or sampled with zero-order hold", choices=MODES
    ),
    "dt": positive(_SIM["dt"], "s", "plant integration step"),
    "duration": positive(_SIM["duration"], "s", "simulated time, a multiple of dt (at most 2**31 - 1 steps)"),
    "control_dt": positive(
        _SIM["dt"] * _SIM["control_substeps"], "s", "controller period in sampled mode, a multiple of dt"
    ),
    "delay": nonnegative(
        "float",
        _SIM["delay_steps"] * _SIM["dt"] * _SIM["control_substeps"],
        "s",
        "sampled mode: delay between computing a command and applying it, a multiple of control_dt",
    ),
}

_RATES = {
    "position": positive(
        None,
        "Hz",
        "sampled mode: rate of the position loop, whose outputs (thrust, desired attitude, its rates) are held "
        "between its updates; a whole fraction of the attitude rate (default: the attitude rate)",
    ),
    "attitude": positive(
        None,
        "Hz",
        "sampled mode: rate of the attitude loop, 1/integration.control_dt when given (default: 1/control_dt)",
    ),
}

_DIVERGENCE = {
    "max_position_error": positive(_SIM["max_position_error"], "m", "a sample is diverged past this ||p - p_d||"),
    "max_speed": positive(_SIM["max_speed"], "m/s", "... or past this ||v||"),
    "max_rate": positive(_SIM["max_rate"], "rad/s", "... or past this ||w|| (15 rad/s = 860 deg/s)"),
}

_METRICS = {
    "window": positive(_SIM["metrics_window"], "s", "final evaluation window (<= duration)"),
    "settle_time": nonnegative(
        "float", _SIM["settle_time"], "s", "start of the settled phase for the max position error"
    ),
}

_SENSORS = {
    "position_sigma": nonnegative("float", 0.0, "m", "std of the position error the controller sees, per axis"),
    "velocity_sigma": nonnegative("float", 0.0, "m/s", "std of the velocity error, per axis"),
    "attitude_sigma_deg": nonnegative("float", 0.0, "deg", "std of the attitude error, per body axis"),
    "rate_sigma": nonnegative("float", 0.0, "rad/s", "std of the body-rate error, per axis"),
    "seed": seed(0, "PRNG seed of the measurement errors (a new draw every step)"),
}

_OUTPUT = {
    "dir": Key("str", OUTPUT_DIRS["output"], "-", "output directory of `jaxquad simulate`"),
    "trajectory": Key("bool", True, "-", "write trajectory.npz"),
    "figures": Key("bool", True, "-", "write the figures"),
    "log_every": Key(
        "int", _SIM["log_every"], "steps", "record every k-th step in the trajectory", low=1, open_low=False
    ),
}

SCENARIO_SECTIONS = {
    "": {"name": limits.NAME},
    "vehicle": _VEHICLE,
    "initial": _INITIAL,
    "controller": _CONTROLLER,
    "controller.position": _POSITION_LOOP,
    "controller.attitude": _ATTITUDE_LOOP,
    "controller.euler": _EULER_LOOP,
    "controller.se3": _SE3,
    "controller.pid": _PID,
    "integration": _INTEGRATION,
    "integration.rates": _RATES,
    "divergence": _DIVERGENCE,
    "metrics": _METRICS,
    "sensors": _SENSORS,
    "output": _OUTPUT,
}
