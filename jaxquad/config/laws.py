"""The control laws a scenario can fly (``controller.kind``), and how gains pytrees are addressed.

Each law's gains and static options are scenario sections (``Law.sections``; ``LAW_SECTIONS`` by kind):

* ``qabc_qasmc``: the paper's QABC + QASMC cascade, ``[controller.position]`` and ``[controller.attitude]``;
* ``euler_fts``: the Euler-angle adaptive backstepping fast-terminal sliding-mode baseline, the same
  ``[controller.position]`` loop and ``[controller.euler]``;
* ``se3``: the geometric SE(3) controller of Lee, Leok & McClamroch (2010), ``[controller.se3]``;
* ``pid``: a cascaded PID, ``[controller.pid]``.

A gain is addressed by the name of its scenario key (``theta``, ``k_R``, ``lambda``): the names are
unique across laws, and each names one field of the law's gains pytree (``lambda`` is the field
``lam``; ``power`` is the field of c = c1/c2, which the file gives as ``c1`` and ``c2``).
``tables`` turns a gains pytree back into the scenario's tables (``jaxquad tune``'s gains.toml).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jaxquad.config.gain_keys import LAW_SECTIONS, TUNABLE
from jaxquad.controllers import cascade, euler_fts, pid, qabc, qasmc, se3
from jaxquad.controllers import gains as gain_paths
from jaxquad.math.vector import Vector3

__all__ = ["LAWS", "LAW_SECTIONS", "TUNABLE", "Law", "tables", "tunable"]


class Law(NamedTuple):
    """One ``controller.kind``: ``build(values, vehicle, dtype) -> (Controller, gains)`` from
    ``values(section) -> dict`` (a section's keys with their defaults); ``sections``: the scenario
    sections of its gains and options; ``switching``: the dotted key
    of its switching law, which tuning replaces by a smooth one, and ``width``: the name of that
    law's boundary-layer width (both None for a law without switching); ``guard``: the dotted key of
    its singularity guard, which tuning flies smooth."""

    build: Callable
    sections: tuple
    guard: str
    switching: str | None = None
    width: str | None = None


def _vec(value, dtype) -> Vector3:
    return Vector3.from_array(jnp.asarray(np.broadcast_to(np.asarray(value, dtype=np.float64), (3,)), dtype))


def _guard(section: dict) -> dict:
    return {
        "max_tilt": math.radians(section["max_tilt_deg"]),
        "vertical_margin": section["vertical_margin"],
        "guard": section["guard"],
        "guard_width": section["guard_width"],
    }


def _position(values, dtype):
    pos = values("controller.position")
    gains = qabc.PositionGains(
        theta=_vec(pos["theta"], dtype),
        eta=_vec(pos["eta"], dtype),
        psi_hat0=_vec(pos["psi_hat0"], dtype),
        gamma_m=jnp.asarray(pos["gamma_m"], dtype),
    )
    options = qabc.PositionOptions(
        law=pos["law"],
        attitude_command=pos["attitude_command"],
        feedforward=pos["feedforward"],
        adapt_mass=pos["gamma_m"] > 0.0,  # γm = 0 is the paper's loop, bit for bit
        **_guard(pos),
    )
    return gains, options


def _qabc_qasmc(values, vehicle, dtype):
    f = lambda v: jnp.asarray(v, dtype)
    position, position_options = _position(values, dtype)
    att = values("controller.attitude")
    attitude = qasmc.AttitudeGains(
        gamma1=f(att["gamma1"]),
        mu1=f(att["mu1"]),
        lam=f(att["lambda"]),
        Lambda_hat0=_vec(att["Lambda_hat0"], dtype),
        eps=f(att["eps"]),
        phi=f(att["phi"]),
        power=f(att["c1"] / att["c2"]),
    )
    options = cascade.CascadeOptions(
        position=position_options,
        attitude=qasmc.AttitudeOptions(surface=att["surface"], rho_patch=att["rho_patch"], switching=att["switching"]),
    )
    return cascade.qabc_qasmc(vehicle, options), cascade.CascadeGains(position=position, attitude=attitude)


def _euler_fts(values, vehicle, dtype):
    f = lambda v: jnp.asarray(v, dtype)
    position, position_options = _position(values, dtype)
    eul = values("controller.euler")
    attitude = euler_fts.EulerAttitudeGains(
        alpha=_vec(eul["alpha"], dtype),
        beta=_vec(eul["beta"], dtype),
        gamma=f(eul["gamma"]),
        k_s=_vec(eul["k_s"], dtype),
        rho=_vec(eul["rho"], dtype),
        k_hat0=_vec(eul["k_hat0"], dtype),
        width=f(eul["width"]),
        threshold=f(eul["threshold"]),
    )
    options = euler_fts.EulerFTSOptions(position=position_options, switching=eul["switching"])
    return euler_fts.euler_fts(vehicle, options), euler_fts.EulerFTSGains(position=position, attitude=attitude)


def _se3(values, vehicle, dtype):
    sec = values("controller.se3")
    gains = se3.SE3Gains(**{name: _vec(sec[name], dtype) for name in se3.SE3Gains._fields})
    return se3.se3(vehicle, qabc.GuardOptions(**_guard(sec))), gains


def _pid(values, vehicle, dtype):
    sec = values("controller.pid")
    gains = pid.PIDGains(**{name: _vec(sec[name], dtype) for name in pid.PIDGains._fields})
    return pid.pid(vehicle, qabc.GuardOptions(**_guard(sec))), gains


LAWS = {
    "qabc_qasmc": Law(
        _qabc_qasmc,
        LAW_SECTIONS["qabc_qasmc"],
        "controller.position.guard",
        switching="controller.attitude.switching",
        width="phi",
    ),
    "euler_fts": Law(
        _euler_fts,
        LAW_SECTIONS["euler_fts"],
        "controller.position.guard",
        switching="controller.euler.switching",
        width="width",
    ),
    "se3": Law(_se3, LAW_SECTIONS["se3"], "controller.se3.guard"),
    "pid": Law(_pid, LAW_SECTIONS["pid"], "controller.pid.guard"),
}


def tunable(kind: str) -> tuple:
    """The gain names ``[tune.bounds]`` accepts for a law."""
    return tuple(name for name, section in TUNABLE.items() if section in LAW_SECTIONS[kind])


def tables(kind: str, gains, c2: float) -> dict:
    """``{section: {key: value}}`` of a law's gains pytree in the scenario's keys (floats, lists of 3);
    ``power`` becomes ``c1 = power · c2`` with the scenario's ``c2``."""
    out: dict = {}
    for section in LAW_SECTIONS[kind]:
        for name, key_section in TUNABLE.items():
            if key_section != section:
                continue
            value = gain_paths.get(gains, gain_paths.parse(gains, name))
            if name == "power":
                out.setdefault(section, {}).update({"c1": float(value) * c2, "c2": c2})
            else:
                out.setdefault(section, {})[name] = (
                    [float(c) for c in value] if isinstance(value, Vector3) else float(value)
                )
    return out
