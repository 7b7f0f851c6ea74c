"""Gains addressed as paths in a law's gains pytree: the one lookup mechanism of the library.

A law's gains are nested ``NamedTuple``s whose leaves are arrays or ``Vector3``s (a Vector3 is one
gain of three components). A gain is named by its path, written with dots, optionally led by
``gains.``: ``gains.attitude.mu1``, ``attitude.mu1``, or a unique tail such as ``mu1``.
``ALIASES`` is the one table of other spellings (scenario keys that are not field names, and the
paper's notation), generated from the laws' declarations (``gain_spec``); dispersions, tuning bounds
and gains files all resolve names here.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from jaxquad.controllers import euler_fts_gains, pid_gains, qabc_gains, qasmc_gains, se3_gains
from jaxquad.controllers.gain_spec import Gain
from jaxquad.math.vector import Vector3

__all__ = ["ALIASES", "GainPath", "GainPathError", "get", "leaves", "parse", "replace"]

GainPath = tuple[str, ...]


def _aliases(gain: Gain) -> tuple[str, ...]:
    """A gain's other spellings: its scenario key where that is not the field (``lambda``), its ratio
    (``c1/c2``) and the paper's notation."""
    ratio = () if gain.ratio is None else ("/".join(part.key for part in gain.ratio),)
    return (*((gain.key,) if gain.key != gain.name else ()), *ratio, *gain.aliases)


# Spelling -> field name, from the laws' declarations (``gain_spec``).
ALIASES = {
    alias: gain.name
    for table in (qabc_gains.POSITION, qasmc_gains.ATTITUDE, euler_fts_gains.EULER, se3_gains.SE3, pid_gains.PID)
    for gain in table.gains()
    for alias in _aliases(gain)
}


class GainPathError(ValueError):
    """A gain name that names no field, or several; the message is one line."""


def _is_node(tree: Any) -> bool:
    return isinstance(tree, tuple) and hasattr(tree, "_fields") and not isinstance(tree, Vector3)


def leaves(gains: Any, prefix: GainPath = ()) -> Iterator[tuple[GainPath, Any]]:
    """``(path, leaf)`` for every gain of a gains pytree, in field order; a Vector3 is one leaf."""
    if _is_node(gains):
        for name in gains._fields:
            yield from leaves(getattr(gains, name), (*prefix, name))
    else:
        yield prefix, gains


def parse(gains: Any, name: str) -> GainPath:
    """The path of the gain ``name`` (module docstring); GainPathError naming the accepted paths
    when no field or several fields match."""
    text = ALIASES.get(name, name)
    parts = tuple(ALIASES.get(part, part) for part in text.split("."))
    if parts[0] == "gains" and len(parts) > 1:
        parts = parts[1:]
    matches = [path for path, _ in leaves(gains) if path[-len(parts) :] == parts]
    if len(matches) != 1:
        accepted = ", ".join(".".join(path) for path, _ in leaves(gains))
        what = "names no gain" if not matches else "is ambiguous"
        raise GainPathError(f"{name!r} {what}; accepted: {accepted}")
    return matches[0]


def get(gains: Any, path: GainPath) -> Any:
    """The gain of ``gains`` at ``path``."""
    for name in path:
        gains = getattr(gains, name)
    return gains


def replace(gains: Any, path: GainPath, value: Any) -> Any:
    """``gains`` with the gain at ``path`` replaced by ``value`` (an array of 3 becomes a Vector3
    where the gain is one)."""
    if not path:
        if isinstance(gains, Vector3) and not isinstance(value, Vector3):
            return Vector3.from_array(value)
        return value
    return gains._replace(**{path[0]: replace(getattr(gains, path[0]), path[1:], value)})
