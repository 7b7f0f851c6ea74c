"""The settings of two runs compared key by key, for messages that name what differs."""

from __future__ import annotations

__all__ = ["differences", "flat"]

_SHOWN = 3  # differing keys named in a message; the rest are counted


def flat(tree: dict, prefix: str = "") -> dict:
    """``{"section.key": value}`` of a nested dict (a table's keys under its dotted path)."""
    out = {}
    for key, value in tree.items():
        dotted = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, dict) and value:
            out.update(flat(value, dotted))
        else:
            out[dotted] = value
    return out


def differences(old: dict, new: dict) -> str:
    """The keys whose values differ between two nested dicts, as ``key: old -> new, ...`` (a key
    one lacks shows as ``(default)``: a scenario that does not give a key has its default); "" when
    they are equal."""
    old, new = flat(old), flat(new)
    keys = sorted(k for k in old.keys() | new.keys() if old.get(k, _MISSING) != new.get(k, _MISSING))
    shown = [f"{k}: {_shown(old, k)} -> {_shown(new, k)}" for k in keys[:_SHOWN]]
    more = f", and {len(keys) - _SHOWN} more" if len(keys) > _SHOWN else ""
    return ", ".join(shown) + more


_MISSING = object()


def _shown(values: dict, key: str) -> str:
    return repr(values[key]) if key in values else "(default)"
