"""One scenario key: its type, unit, default and accepted values, and the check of a given value.

A ``Key`` states what a key accepts once; ``Key.accepted`` says it in words for the error messages and
the scenario-file reference, and ``check`` raises ``ScenarioError`` with the one-line message
``"<dotted key> = <value>: expected <accepted>"``, the value in TOML syntax (``shown``). Every PRNG seed
is a ``seed`` key: an integer in [0, SEED_MAX], the seeds that JAX keeps whole without x64.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from dataclasses import dataclass
from typing import Any

from jaxquad.config.shown import CONTROL, PATH_MAX, shown
from jaxquad.studies.seeds import SEED_MAX

__all__ = [
    "INF",
    "MAX_ITEMS",
    "MAX_STRING",
    "SEED_MAX",
    "Key",
    "ScenarioError",
    "check",
    "dataclass_defaults",
    "fail",
    "nonnegative",
    "positive",
    "seed",
]

INF = math.inf
MAX_STRING = PATH_MAX  # characters of a string key (a path, at most)
MAX_ITEMS = 10_000  # numbers of a list key

_NUMBERS = {
    "float": "a finite number",
    "int": "an integer",
    "vec2": "2 finite numbers",
    "vec3": "a finite number or 3 of them",
    "vec4": "4 finite numbers",
    "list": f"a non-empty list of at most {MAX_ITEMS} finite numbers",
}


class ScenarioError(ValueError):
    """A scenario key has a value that is not accepted; the message is one line."""


@dataclass(frozen=True)
class Key:
    """One key: ``type`` in float | int | bool | str | vec2 | vec3 | vec4 | list | choice; ``low``/``high``
    bounds (``open_low``: strictly greater; for a str, ``high`` is its most characters, MAX_STRING by
    default); ``choices`` for choice; ``allow_inf`` lets +inf pass; ``required``: the key has no
    default and must be given (distribution parameters)."""

    type: str
    default: Any
    unit: str
    doc: str
    low: float | None = None
    high: float | None = None
    open_low: bool = True
    choices: tuple = ()
    allow_inf: bool = False
    required: bool = False

    def accepted(self) -> str:
        """What the key accepts, in words (used by error messages and the docs)."""
        if self.type == "choice":
            return "one of " + ", ".join(shown(c) for c in self.choices)
        if self.type == "bool":
            return "true or false"
        if self.type == "str":
            return f"a string of at most {self.longest()} characters, without control characters"
        bounds = []
        if self.low is not None:
            bounds.append(("> " if self.open_low else ">= ") + f"{self.low:g}")
        if self.high is not None:
            bounds.append(f"<= {self.high}" if self.type == "int" else f"<= {self.high:g}")
        text = _NUMBERS[self.type] + (" " + " and ".join(bounds) if bounds else "")
        return text + (" (inf allowed)" if self.allow_inf else "")

    def longest(self) -> int:
        """The most characters of a str key."""
        return int(self.high) if self.high is not None else MAX_STRING


def positive(default, unit: str, doc: str, **kw) -> Key:
    """A float key > 0."""
    return Key("float", default, unit, doc, low=0.0, **kw)


def nonnegative(type_: str, default, unit: str, doc: str, **kw) -> Key:
    """A key of ``type_`` (float, int, vec3, ...) whose numbers are >= 0."""
    return Key(type_, default, unit, doc, low=0.0 if type_ != "int" else 0, open_low=False, **kw)


def seed(default: int, doc: str) -> Key:
    """A PRNG seed: an integer in [0, SEED_MAX] (``jaxquad.studies.seeds``); every seed key is one."""
    return Key("int", default, "-", doc, low=0, open_low=False, high=SEED_MAX)


def dataclass_defaults(cls) -> dict:
    """``{field name: default}`` of a dataclass's fields that have a plain default."""
    return {f.name: f.default for f in dataclasses.fields(cls) if f.default is not dataclasses.MISSING}


def fail(name: str, value, key: Key):
    """Raise the one-line ScenarioError of a value that ``key`` does not accept."""
    raise ScenarioError(f"{name} = {shown(value)}: expected {key.accepted()}")


def _check_number(name: str, value, key: Key, given) -> None:
    """One number in range; ``given``: the whole value, which the message shows."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        fail(name, given, key)
    if isinstance(value, int) and abs(value) > sys.float_info.max:  # no 64-bit float holds it (10**400)
        fail(name, given, key)
    if isinstance(value, float) and (math.isnan(value) or (math.isinf(value) and not (key.allow_inf and value > 0))):
        fail(name, given, key)
    if key.low is not None and (value <= key.low if key.open_low else value < key.low):
        fail(name, given, key)
    if key.high is not None and value > key.high:
        fail(name, given, key)


def _check_numbers(name: str, value, key: Key) -> None:
    """list, vec2, vec3 (one number stands for three), vec4: every item a number in range."""
    given = value
    if key.type == "list":
        if not isinstance(value, list) or not 0 < len(value) <= MAX_ITEMS:
            fail(name, value, key)
    else:
        size = int(key.type[-1])
        if key.type == "vec3" and isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value] * 3
        if not isinstance(value, list) or len(value) != size:
            fail(name, given, key)
    for item in value:
        _check_number(name, item, key, given)


def check(name: str, value, key: Key) -> None:
    """Raise ScenarioError unless ``key`` accepts ``value`` (``name``: the dotted key, for the message)."""
    if key.type == "choice":
        if value not in key.choices:
            fail(name, value, key)
    elif key.type == "str":
        if not isinstance(value, str) or len(value) > key.longest() or CONTROL.search(value):
            fail(name, value, key)
    elif key.type == "bool":
        if not isinstance(value, bool):
            fail(name, value, key)
    elif key.type == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            fail(name, value, key)
        _check_number(name, value, key, value)
    elif key.type == "float":
        _check_number(name, value, key, value)
    else:
        _check_numbers(name, value, key)
