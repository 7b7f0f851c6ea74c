"""Reading a scenario dict: the table at a dotted section path, and a section's keys with their defaults."""

from __future__ import annotations

from jaxquad.config.files import section
from jaxquad.config.schema import KINDED, SECTIONS

__all__ = ["defaults", "section", "values"]


def defaults(path: str, kind: str | None = None) -> dict:
    """``{key: default}`` of section ``path`` (of its kind ``kind``, for a kinded section)."""
    keys = KINDED[path][kind] if kind is not None else SECTIONS[path]
    return {name: key.default for name, key in keys.items()}


def values(doc: dict, path: str) -> dict:
    """The keys of section ``path`` of a scenario dict, with the defaults of those it does not give."""
    node = section(doc, path)
    kind = node.get("kind") if path in KINDED else None
    return {**defaults(path, kind), **node}
