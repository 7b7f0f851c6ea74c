"""The gains of the QABC position loop (``qabc.PositionGains``), declared once (``gain_spec``)."""

from __future__ import annotations

from jaxquad.controllers.gain_spec import Gain, GainTable

__all__ = ["POSITION"]

POSITION = GainTable(
    (
        Gain("theta", "vec3", [0.8, 0.5, 0.4], "1/s", "backstepping gains theta"),
        Gain("eta", "vec3", 0.5, "1/m^2", "adaptation rates eta of psi_hat", open_low=False),
        Gain(
            "psi_hat0", "vec3", 2.0, "1/s", "initial adaptive gain psi_hat(0)", open_low=False, aliases=("psi_hat(0)",)
        ),
        Gain(
            "gamma_m",
            "float",
            0.0,
            "kg s^2/m^2",
            "mass adaptation rate (0: none, the paper's law; not in the paper, D31)",
            open_low=False,
        ),
    )
)
