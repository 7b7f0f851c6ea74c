"""The gains of the QASMC attitude loop (``qasmc.AttitudeGains``), declared once (``gain_spec``): the
fractional power c = c1/c2 is one gain, which the scenario file gives as c1 and c2."""

from __future__ import annotations

from jaxquad.controllers.gain_spec import FileKey, Gain, GainTable

__all__ = ["ATTITUDE"]

_C1 = FileKey("c1", "float", 3.0, "-", "numerator of the fractional power c = c1/c2 < 1")
_C2 = FileKey("c2", "float", 5.0, "-", "denominator of c = c1/c2")

ATTITUDE = GainTable(
    (
        Gain("gamma1", "float", 10.0, "rad/s", "surface weight gamma1"),
        _C1,
        _C2,
        Gain("mu1", "float", 10.0, "N m s/rad", "linear surface feedback mu1"),
        Gain("lambda", "float", 0.2, "N m/rad", "adaptation rate lambda of Lambda_hat", field="lam"),
        Gain(
            "Lambda_hat0",
            "vec3",
            1.0,
            "N m",
            "initial switching gain Lambda_hat(0)",
            open_low=False,
            aliases=("Lambda_hat(0)",),
        ),
        Gain("eps", "float", 0.01, "-", "threshold epsilon of the fractional power", high=1.0, dispersible=False),
        Gain("phi", "float", 0.05, "rad/s", "boundary-layer width of the switching surrogate", dispersible=False),
        Gain("power", "float", None, "-", "power c = c1/c2", high=1.0, dispersible=False, ratio=(_C1, _C2)),
    )
)
