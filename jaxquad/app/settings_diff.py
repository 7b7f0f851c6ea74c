"""The settings of two runs compared key by key, for messages that name what differs."""

from __future__ import annotations

__all__ = ["differences"]

_SHOWN = 3  # differing keys named in a message; the rest are counted


def differences(old: dict, new: dict) -> str:
    """The keys whose values differ between two runs' settings (``{"section.key": value}``,
    ``config.identity.settings``), as ``key: old -> new, ...`` (a key one lacks shows as
    ``(default)``: a scenario that does not give a key has its default); "" when they are equal."""
    keys = sorted(k for k in old.keys() | new.keys() if old.get(k, _MISSING) != new.get(k, _MISSING))
    shown = [f"{k}: {_shown(old, k)} -> {_shown(new, k)}" for k in keys[:_SHOWN]]
    more = f", and {len(keys) - _SHOWN} more" if len(keys) > _SHOWN else ""
    return ", ".join(shown) + more


_MISSING = object()


def _shown(values: dict, key: str) -> str:
    return repr(values[key]) if key in values else "(default)"
