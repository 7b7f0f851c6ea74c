"""Reading a scenario dict: the table at a dotted section path, and a section's keys with their defaults."""

from __future__ import annotations

from jaxquad.config.schema import KINDED, SECTIONS

__all__ = ["defaults", "section", "values"]


def section(doc: dict, path: str, create: bool = False):
    """The table at the dotted ``path`` of ``doc`` ({} where absent; ``create``: add the missing tables)."""
    node = doc
    for part in [p for p in path.split(".") if p]:
        if create:
            node = node.setdefault(part, {})
        else:
            node = node.get(part, {}) if isinstance(node, dict) else {}
    return node


def defaults(path: str, kind: str | None = None) -> dict:
    """``{key: default}`` of section ``path`` (of its kind ``kind``, for a kinded section)."""
    keys = KINDED[path][kind] if kind is not None else SECTIONS[path]
    return {name: key.default for name, key in keys.items()}


def values(doc: dict, path: str) -> dict:
    """The keys of section ``path`` of a scenario dict, with the defaults of those it does not give."""
    node = section(doc, path)
    kind = node.get("kind") if path in KINDED else None
    return {**defaults(path, kind), **node}
