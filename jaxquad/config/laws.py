"""The control laws a scenario can fly (``controller.kind``), and how gains pytrees are addressed.

Each law's gains and static options are scenario sections (``Law.sections``; ``LAW_SECTIONS`` by kind):

* ``qabc_qasmc``: the paper's QABC + QASMC cascade, ``[controller.position]`` and ``[controller.attitude]``;
* ``euler_fts``: the Euler-angle adaptive backstepping fast-terminal sliding-mode baseline, the same
  ``[controller.position]`` loop and ``[controller.euler]``;
* ``se3``: the geometric SE(3) controller of Lee, Leok & McClamroch (2010), ``[controller.se3]``;
* ``pid``: a cascaded PID, ``[controller.pid]``.

A gain is addressed by the name of its scenario key (``theta``, ``k_R``, ``lambda``): the names are
unique across laws, and each names one field of the law's gains pytree (``lambda`` is the field
``lam``; ``power`` is the field of c = c1/c2, which the file gives as ``c1`` and ``c2``). Each law's
gains are built field by field from their declaration (``gain_keys.DECLARED``), and ``tables`` turns
a gains pytree back into the scenario's tables (``jaxquad tune``'s gains.toml).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, NamedTuple

import jax.numpy as jnp
import numpy as np

from jaxquad.config.gain_keys import DECLARED, LAW_SECTIONS, TUNABLE, declared
from jaxquad.controllers import cascade, euler_fts, euler_fts_gains, pid, qabc, qabc_gains, qasmc, qasmc_gains, se3
from jaxquad.controllers import gains as gain_paths
from jaxquad.controllers.gain_spec import Gain
from jaxquad.math.vector import Vector3

if TYPE_CHECKING:  # typed imports the schema, which imports this module
    from jaxquad.config.typed import Section

__all__ = ["LAWS", "LAW_SECTIONS", "TUNABLE", "Law", "tables", "tunable"]


class Law(NamedTuple):
    """One ``controller.kind``: ``build(section, vehicle, dtype) -> (Controller, gains)`` from
    ``section(path) -> typed.Section`` (the scenario's section at that path); ``sections``: the scenario
    sections of its gains and options; ``switching``: the dotted key
    of its switching law, which tuning replaces by a smooth one, and ``width``: the name of that
    law's boundary-layer width (both None for a law without switching); ``guard``: the dotted key of
    its singularity guard, which tuning flies smooth; ``loops``: whether its position and attitude loops
    run apart (a cascade, ``Controller.loops``: ``integration.rates``)."""

    build: Callable
    sections: tuple
    guard: str
    switching: str | None = None
    width: str | None = None
    loops: bool = False


def _vec(value, dtype) -> Vector3:
    return Vector3.from_array(jnp.asarray(np.broadcast_to(np.asarray(value, dtype=np.float64), (3,)), dtype))


def _guard(section: Section) -> dict:
    return {
        "max_tilt": math.radians(section.max_tilt_deg),
        "vertical_margin": section.vertical_margin,
        "guard": section.guard,
        "guard_width": section.guard_width,
    }


def _value(gain: Gain, section: Section, dtype):
    """The leaf of a declared gain from its section: a Vector3 or a scalar array; a ratio gain is the
    quotient of its two keys."""
    ratio = gain.ratio
    value = section.value(gain.key) if ratio is None else section.value(ratio[0].key) / section.value(ratio[1].key)
    return _vec(value, dtype) if gain.type == "vec3" else jnp.asarray(value, dtype)


def _gains(cls, section: str, sections, dtype):
    """The gains NamedTuple ``cls`` of a section, field by field from its declaration (``DECLARED``)."""
    given = sections(section)
    return cls(**{gain.name: _value(gain, given, dtype) for gain in DECLARED[section].gains()})


def _position(sections, dtype):
    pos = sections("controller.position")
    gains = _gains(qabc.PositionGains, "controller.position", sections, dtype)
    options = qabc.PositionOptions(
        law=pos.law,
        attitude_command=pos.attitude_command,
        feedforward=pos.feedforward,
        adapt_mass=pos.value(qabc_gains.POSITION.gamma_m.key) > 0.0,  # γm = 0 is the paper's loop, bit for bit
        **_guard(pos),
    )
    return gains, options


def _qabc_qasmc(sections, vehicle, dtype):
    position, position_options = _position(sections, dtype)
    att = sections("controller.attitude")
    attitude = _gains(qasmc.AttitudeGains, "controller.attitude", sections, dtype)
    options = cascade.CascadeOptions(
        position=position_options,
        attitude=qasmc.AttitudeOptions(surface=att.surface, rho_patch=att.rho_patch, switching=att.switching),
    )
    return cascade.qabc_qasmc(vehicle, options), cascade.CascadeGains(position=position, attitude=attitude)


def _euler_fts(sections, vehicle, dtype):
    position, position_options = _position(sections, dtype)
    attitude = _gains(euler_fts.EulerAttitudeGains, "controller.euler", sections, dtype)
    options = euler_fts.EulerFTSOptions(position=position_options, switching=sections("controller.euler").switching)
    return euler_fts.euler_fts(vehicle, options), euler_fts.EulerFTSGains(position=position, attitude=attitude)


def _se3(sections, vehicle, dtype):
    gains = _gains(se3.SE3Gains, "controller.se3", sections, dtype)
    return se3.se3(vehicle, qabc.GuardOptions(**_guard(sections("controller.se3")))), gains


def _pid(sections, vehicle, dtype):
    gains = _gains(pid.PIDGains, "controller.pid", sections, dtype)
    return pid.pid(vehicle, qabc.GuardOptions(**_guard(sections("controller.pid")))), gains


LAWS = {
    "qabc_qasmc": Law(
        _qabc_qasmc,
        LAW_SECTIONS["qabc_qasmc"],
        "controller.position.guard",
        switching="controller.attitude.switching",
        width=qasmc_gains.ATTITUDE.phi.key,
        loops=True,
    ),
    "euler_fts": Law(
        _euler_fts,
        LAW_SECTIONS["euler_fts"],
        "controller.position.guard",
        switching="controller.euler.switching",
        width=euler_fts_gains.EULER.width.key,
        loops=True,
    ),
    "se3": Law(_se3, LAW_SECTIONS["se3"], "controller.se3.guard"),
    "pid": Law(_pid, LAW_SECTIONS["pid"], "controller.pid.guard"),
}


def tunable(kind: str) -> tuple:
    """The gain names ``[tune.bounds]`` accepts for a law."""
    return tuple(name for name, section in TUNABLE.items() if section in LAW_SECTIONS[kind])


def tables(kind: str, gains, sections) -> dict:
    """``{section: {key: value}}`` of a law's gains pytree in the scenario's keys (floats, lists of 3),
    from its sections' declarations; a ratio gain c = c1/c2 becomes ``c1 = c · c2`` with the scenario's
    ``c2`` (``sections(path) -> typed.Section``: the scenario's section at that path)."""
    out: dict = {}
    for section in LAW_SECTIONS[kind]:
        for name, key_section in TUNABLE.items():
            if key_section != section:
                continue
            gain = declared(section, name)
            value = gain_paths.get(gains, gain_paths.parse(gains, gain.name))
            if gain.ratio is not None:
                numerator, denominator = (part.key for part in gain.ratio)
                given = sections(section).value(denominator)
                out.setdefault(section, {}).update({numerator: float(value) * given, denominator: given})
            else:
                out.setdefault(section, {})[name] = (
                    [float(c) for c in value] if isinstance(value, Vector3) else float(value)
                )
    return out
