"""The gains of each control law by the names of their scenario keys: what ``[tune.bounds]`` can name
and what a gains file (``jaxquad tune``'s gains.toml) may hold. This module imports nothing of JAX,
so that a gains file is checked before JAX is imported.

A gain's name is unique across laws (``theta``, ``k_R``, ``lambda``); ``power`` is c = c1/c2, which a
scenario file gives as ``c1`` and ``c2``.
"""

from __future__ import annotations

__all__ = ["LAW_SECTIONS", "TUNABLE", "file_keys"]

# Gains that `[tune.bounds]` can name -> the section of their scenario key: a key given there is tuned
# within [low, high] (high may be inf), when it is a gain of the scenario's controller.kind.
TUNABLE = {
    **dict.fromkeys(("theta", "eta", "psi_hat0", "gamma_m"), "controller.position"),
    **dict.fromkeys(("gamma1", "mu1", "lambda", "Lambda_hat0", "eps", "phi", "power"), "controller.attitude"),
    **dict.fromkeys(("alpha", "beta", "gamma", "k_s", "rho", "k_hat0", "width", "threshold"), "controller.euler"),
    **dict.fromkeys(("k_x", "k_v", "k_R", "k_omega"), "controller.se3"),
    **dict.fromkeys(("kp", "ki", "kd", "k_att", "k_rate"), "controller.pid"),
}

# The sections of each law's gains and options, by ``controller.kind``.
LAW_SECTIONS = {
    "qabc_qasmc": ("controller.position", "controller.attitude"),
    "euler_fts": ("controller.position", "controller.euler"),
    "se3": ("controller.se3",),
    "pid": ("controller.pid",),
}


def file_keys(section: str) -> tuple:
    """The keys of ``section`` that a gains file may give: its gains, ``power`` as ``c1`` and ``c2``."""
    names = [name for name, owner in TUNABLE.items() if owner == section]
    return tuple(key for name in names for key in (("c1", "c2") if name == "power" else (name,)))
