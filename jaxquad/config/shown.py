"""A value as an error message shows it: in TOML syntax, as the user would write it, cut to a short excerpt.

``shown(True)`` is ``true``, ``shown(datetime(1979, 5, 27, 7, 32))`` is ``1979-05-27T07:32:00``,
``shown(math.inf)`` is ``inf``, a string is a TOML literal string (``'paper'``) or, where it holds a
quote or a control character, a basic one; tables are inline tables. A value whose text would exceed
``EXCERPT`` characters is cut there and ends with ``… (N items)`` or ``… (N characters)``, tables and
arrays more than ``NESTING`` deep are ``{… (N items)}``, and no text exceeds ``LONGEST``, so that a
10-million-element array, a 50 MB string or 2000 nested tables give a message of one short line.
This module imports nothing of JAX.
"""

from __future__ import annotations

import datetime
import json
import math
import numbers
import re

__all__ = ["CONTROL", "EXCERPT", "LONGEST", "NESTING", "PATH_MAX", "shown", "shown_key", "shown_path"]

EXCERPT = 60  # characters of a value that a message shows at most (before its "… (N items)")
NESTING = 3  # tables and arrays shown one inside the other; deeper ones are "{… (N items)}"
LONGEST = 3 * EXCERPT  # characters of any value's text
PATH_MAX = 4096  # characters of a path, which a message shows whole

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")
# Control characters (C0, DEL, C1) and the separators that end a line for str.splitlines.
CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029]")
_UNESCAPED_BY_JSON = re.compile("[\x7f-\x9f\u2028\u2029]")


def _string(text: str, limit: int = EXCERPT) -> str:
    if len(text) > limit:
        return _string(text[:limit], limit) + f"… ({len(text)} characters)"
    if "'" not in text and not CONTROL.search(text):
        return f"'{text}'"
    basic = json.dumps(text, ensure_ascii=False)  # a JSON string is a TOML basic string, once these are escaped
    return _UNESCAPED_BY_JSON.sub(lambda match: f"\\u{ord(match.group()):04x}", basic)


def _number(value) -> str:
    if isinstance(value, int):
        if value.bit_length() > 3 * EXCERPT:  # str() of a huge int is slow, and refused past 4300 digits
            return f"{'-' if value < 0 else ''}an integer of about {int(value.bit_length() * math.log10(2))} digits"
        return str(value)
    if math.isnan(value):
        return "nan"
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return repr(float(value))


def _items(pieces, count: int, opening: str, closing: str) -> str:
    """``opening`` + the pieces joined by ", " + ``closing``, cut after EXCERPT characters."""
    out: list[str] = []
    length = 0
    for piece in pieces:
        if length > EXCERPT:
            return opening + ", ".join(out) + f", … ({count} items){closing}"
        out.append(piece)
        length += len(piece) + 2
    return opening + ", ".join(out) + closing


def _shown(value, depth: int) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return _number(int(value))
    if isinstance(value, numbers.Real):
        return _number(float(value))
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, (datetime.datetime, datetime.date, datetime.time)):
        text = value.isoformat()
        return text[:-6] + "Z" if text.endswith("+00:00") else text
    if isinstance(value, (list, tuple)):
        if depth == NESTING and value:
            return f"[… ({len(value)} items)]"
        return _items((_shown(item, depth + 1) for item in value), len(value), "[", "]")
    if isinstance(value, dict):
        if depth == NESTING and value:
            return f"{{… ({len(value)} items)}}"
        pairs = (f"{shown_key(k)} = {_shown(v, depth + 1)}" for k, v in value.items())
        return _items(pairs, len(value), "{", "}")
    return _string(str(value))


def shown_key(key) -> str:
    """One key of a table as TOML writes it: bare (``mass``), else quoted (``"a\\rb"``), cut to EXCERPT."""
    text = str(key)
    return text if len(text) <= EXCERPT and _BARE_KEY.fullmatch(text) else _string(text)


def shown(value) -> str:
    """``value`` (a number, string, boolean, date or time, or lists and tables of them) in TOML syntax,
    at most LONGEST characters: about EXCERPT of each table or array, NESTING of them deep (module
    docstring)."""
    text = _shown(value, 0)
    return text if len(text) <= LONGEST else text[:LONGEST] + "…"


def shown_path(path) -> str:
    """A file's path as the user gave it, whole (up to PATH_MAX characters)."""
    return _string(str(path), limit=PATH_MAX)
