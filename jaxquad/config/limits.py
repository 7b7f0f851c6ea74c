"""What a scenario may be, checked as it is read, before JAX is imported.

A scenario file is a regular file (not a device, a pipe or a socket, which may never end) of at most
``FILE_BYTES``; its tables and arrays nest at most ``DEPTH`` deep (the schema's deepest key,
``montecarlo.truth.inertia.phase.low``, is 5), an array holds at most ``ARRAY`` items and a string
at most ``keys.MAX_STRING`` characters; a float that TOML gives beyond a 64-bit float (``1e400``,
which would become inf, or ``1e-400``, which would become 0) is refused as written. ``NAME`` is the
top-level ``name`` key, shown in every output: at most ``NAME_LENGTH`` characters.
"""

from __future__ import annotations

import math
import re
import stat
import sys
import tomllib

from jaxquad.config.keys import MAX_ITEMS, MAX_STRING, Key, ScenarioError
from jaxquad.config.keys import check as check_key
from jaxquad.config.shown import EXCERPT, shown, shown_key

__all__ = [
    "ARRAY",
    "DEPTH",
    "FILE_BYTES",
    "KEY_LENGTH",
    "NAME",
    "NAME_LENGTH",
    "LimitError",
    "check",
    "check_name",
    "excerpt",
    "file_type",
    "parsed",
]

FILE_BYTES = 2**20  # 1 MiB: the built-in scenarios take 5 kB at most
DEPTH = 10  # tables and arrays, one inside the other
ARRAY = MAX_ITEMS  # items of one array: the most of a list key
NAME_LENGTH = 100  # characters of the scenario's name
KEY_LENGTH = 64  # characters of a key (the schema's longest has 18)
NAME = Key("str", "paper", "-", "scenario name, shown in outputs", high=NAME_LENGTH)

_NONZERO_MANTISSA = re.compile(r"[+-]?[0_.]*[1-9]")


class LimitError(ScenarioError):
    """A scenario beyond what one may be (module docstring); the message is one line."""


class _Lost(float):
    """A float of a TOML text that a 64-bit float does not hold: ``text`` as written, ``problem`` why."""

    text: str
    problem: str


def _float(text: str) -> float:
    """``parse_float`` of tomllib: a float, or a ``_Lost`` one where the text overflows or underflows."""
    value = float(text.replace("_", ""))
    if math.isinf(value) and text.lstrip("+-") != "inf":
        problem = f"overflows a 64-bit float (the largest is {sys.float_info.max:.4g})"
    elif value == 0.0 and _NONZERO_MANTISSA.match(text.lower().partition("e")[0]):
        problem = "underflows to 0 in a 64-bit float (the smallest is 5e-324)"
    else:
        return value
    lost = _Lost(value)
    lost.text, lost.problem = text, problem
    return lost


def excerpt(text: str) -> str:
    """``text`` cut to a few times EXCERPT characters (for messages of the parser)."""
    return text if len(text) <= 3 * EXCERPT else text[: 3 * EXCERPT] + "…"


def file_type(mode: int) -> str:
    """What a file of ``os.stat`` mode ``mode`` that is no regular file is, in words."""
    kinds = {stat.S_ISCHR: "character device", stat.S_ISBLK: "block device", stat.S_ISFIFO: "pipe"}
    other = "socket" if stat.S_ISSOCK(mode) else "special file"
    return next((name for test, name in kinds.items() if test(mode)), other)


def _check_keys(table: dict, path: str, where: str) -> None:
    """Every key of the table at ``path`` has at most KEY_LENGTH characters."""
    for key in table:
        if len(key) > KEY_LENGTH:
            inside = excerpt(path) + "." if path else ""
            raise ScenarioError(
                f"{inside}{shown_key(key)} ({where}): a key of {len(key)} characters; expected at most {KEY_LENGTH}"
            )


def check(doc: dict, where: str) -> None:
    """ScenarioError at the first value of ``doc`` (a parsed file or override) beyond the limits (module
    docstring); ``where`` names its origin (``in --config 'a.toml'``). Walks without recursion."""
    _check_keys(doc, "", where)
    stack: list = [(shown_key(key), value, 1) for key, value in reversed(doc.items())]
    while stack:
        path, value, depth = stack.pop()
        if depth > DEPTH:
            raise ScenarioError(
                f"{excerpt(path)} ({where}): tables or arrays nested more than {DEPTH} deep; "
                f"a scenario nests at most {DEPTH}"
            )
        if isinstance(value, _Lost):
            raise ScenarioError(
                f"{path} = {excerpt(value.text)} ({where}): {value.problem}; expected a number it holds"
            )
        if isinstance(value, str) and len(value) > MAX_STRING:
            raise ScenarioError(
                f"{path} = {shown(value)} ({where}): expected a string of at most {MAX_STRING} characters"
            )
        if isinstance(value, list):
            if len(value) > ARRAY:
                raise ScenarioError(f"{path} = {shown(value)} ({where}): expected an array of at most {ARRAY} items")
            stack += [(f"{path}[{i}]", item, depth + 1) for i, item in reversed(list(enumerate(value)))]
        if isinstance(value, dict):
            stack += [(f"{path}.{shown_key(key)}", item, depth + 1) for key, item in reversed(value.items())]
            _check_keys(value, path, where)


def parsed(text: str) -> dict:
    """The TOML ``text`` as a dict (its floats beyond a 64-bit float marked for ``check``); LimitError
    where it nests too deep to parse, ValueError (tomllib.TOMLDecodeError) for text that is not TOML."""
    try:
        doc = tomllib.loads(text, parse_float=_float)
    except RecursionError:  # inline tables or arrays one inside the other
        raise LimitError(f"tables or arrays nested more than {DEPTH} deep; a scenario nests at most {DEPTH}") from None
    return doc


def check_name(doc: dict) -> None:
    """ScenarioError unless the scenario's ``name`` (when given) is one that ``NAME`` accepts."""
    if "name" in doc:
        check_key("name", doc["name"], NAME)
