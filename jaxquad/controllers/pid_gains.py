"""The gains of the cascaded PID (``pid.PIDGains``), declared once (``gain_spec``)."""

from __future__ import annotations

from jaxquad.controllers.gain_spec import Gain, GainTable

__all__ = ["PID"]

PID = GainTable(
    (
        Gain("kp", "vec3", 6.75, "1/s^2", "pid: position gain kp (poles at -1.5 rad/s: 3 x 1.5^2)", open_low=False),
        Gain("ki", "vec3", 3.375, "1/s^3", "pid: integral gain ki (1.5^3)", open_low=False),
        Gain("kd", "vec3", 4.5, "1/s", "pid: velocity gain kd (3 x 1.5)", open_low=False),
        Gain("k_att", "vec3", 6.0, "1/s", "pid: attitude gain k_att (rate setpoint per rad of error)"),
        Gain("k_rate", "vec3", 25.0, "1/s", "pid: body-rate gain k_rate (angular acceleration per rad/s)"),
    )
)
