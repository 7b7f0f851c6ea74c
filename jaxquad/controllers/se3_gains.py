"""The gains of the geometric SE(3) controller (``se3.SE3Gains``), declared once (``gain_spec``)."""

from __future__ import annotations

from jaxquad.controllers.gain_spec import Gain, GainTable

__all__ = ["SE3"]

SE3 = GainTable(
    (
        Gain("k_x", "vec3", 21.875, "N/m", "se3: position gain k_x (m0 wn^2, wn = 2.5 rad/s)"),
        Gain("k_v", "vec3", 15.75, "N s/m", "se3: velocity gain k_v (2 zeta m0 wn, zeta = 0.9)"),
        Gain("k_R", "vec3", [128.0, 128.0, 224.0], "N m/rad", "se3: attitude gain k_R (J0 wa^2, wa = 8 rad/s)"),
        Gain(
            "k_omega",
            "vec3",
            [28.8, 28.8, 50.4],
            "N m s/rad",
            "se3: body-rate gain k_omega (2 zeta_a J0 wa, zeta_a = 0.9)",
        ),
    )
)
