"""The gains of the Euler-angle FTSMC attitude loop (``euler_fts.EulerAttitudeGains``), declared once
(``gain_spec``)."""

from __future__ import annotations

from jaxquad.controllers.gain_spec import Gain, GainTable

__all__ = ["EULER"]

EULER = GainTable(
    (
        Gain("alpha", "vec3", 5.0, "1/s", "euler_fts: linear weight alpha of the Euler-angle error in s"),
        Gain(
            "beta",
            "vec3",
            3.0,
            "rad^(1-gamma)/s",
            "euler_fts: fast-terminal weight beta of sig(e)^gamma in s",
            open_low=False,
        ),
        Gain("gamma", "float", 0.6, "-", "euler_fts: fast-terminal power gamma", high=0.999),
        Gain("k_s", "vec3", 5.0, "1/s", "euler_fts: linear reaching gain k_s"),
        Gain("rho", "vec3", 1.0, "1/s^2", "euler_fts: adaptation rate rho of k_hat", open_low=False),
        Gain("k_hat0", "vec3", 0.5, "rad/s^2", "euler_fts: initial switching gain k_hat(0)", open_low=False),
        Gain("width", "float", 0.05, "rad/s", "euler_fts: boundary-layer width of the switching surrogate"),
        Gain("threshold", "float", 0.01, "rad", "euler_fts: threshold eps of the fractional power", high=1.0),
    )
)
