"""How a control law declares its gains, once: per field of its gains ``NamedTuple``, the scenario key,
unit, default, accepted range, doc line, and whether ``jaxquad tune`` may tune it and ``[montecarlo]``
may disperse it. ``jaxquad.config`` generates from these declarations the schema's keys, the builder
of the gains pytree, the tunable and dispersible gains and the gains file's tables.

This module and the declarations (``<law>_gains.py``) import nothing of JAX, so that a scenario is
checked before JAX is imported.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

__all__ = ["FileKey", "Gain", "GainTable", "ScenarioKey"]


@dataclass(frozen=True)
class ScenarioKey:
    """A scenario key as ``config.keys.Key`` states it: ``key``, ``type`` (float: a scalar, vec3: a
    Vector3), ``default``, ``unit``, ``doc`` and the accepted range ``low``/``high``/``open_low``."""

    key: str
    type: str
    default: Any
    unit: str
    doc: str
    low: float | None = 0.0
    high: float | None = None
    open_low: bool = True


@dataclass(frozen=True)
class FileKey(ScenarioKey):
    """A scenario key that is no gain itself but part of one (``Gain.ratio``)."""


@dataclass(frozen=True)
class Gain(ScenarioKey):
    """One field of a law's gains, its scenario key (``ScenarioKey``) and: ``field`` the NamedTuple's
    field where the key is not a Python name (``lambda`` is ``lam``); ``ratio``: the file gives the gain
    as the quotient of two keys (c = c1/c2), and ``key`` names it in ``[tune.bounds]`` only; ``default``
    is then None. ``aliases``: other spellings of the gain (the paper's notation), which
    ``controllers.gains.parse`` accepts."""

    tunable: bool = True
    dispersible: bool = True
    field: str = ""
    ratio: tuple[FileKey, FileKey] | None = None
    aliases: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        """The field of the gains NamedTuple."""
        return self.field or self.key


class GainTable(tuple):
    """A section's declaration: its gains and the file keys they are made of (``FileKey``), in the
    order of the scenario file; ``table.<field>`` is the Gain of a field."""

    def gains(self) -> tuple[Gain, ...]:
        """The gains, in the file's order (the gains NamedTuple's order)."""
        return tuple(entry for entry in self if isinstance(entry, Gain))

    def __getattr__(self, field: str) -> Gain:
        for gain in self.gains():
            if gain.name == field:
                return gain
        raise AttributeError(field)
