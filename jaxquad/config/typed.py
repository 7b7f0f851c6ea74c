"""A scenario as one typed, frozen value: a tree of sections, one frozen dataclass per section.

The classes are generated from the schema (``jaxquad.config.schema``), so that each key's type,
unit, default, accepted values and doc line stay written once: each field of a section carries its
``Key`` in its metadata (``Section.schema``), and the scenario reference is generated from the same
``Key`` objects. The tree follows the file: ``scenario.vehicle.rotors.k_f``,
``scenario.truth.mass.amplitude``, ``scenario.montecarlo.controller.attitude.mu1.kind``. A section
of a kinded table (``[truth.mass]``, ``[reference]``, a ``[montecarlo...]`` distribution) is the class
of its kind, with that kind's keys only. A key that is a Python keyword (``lambda``) is the field
``lambda_``; ``value(key)`` reads a field by its scenario key.

``from_document`` turns a validated document (``validate.validate``: the keys and their types are
checked there) into the value, lists as tuples; ``document`` turns it back (the keys the files
gave and those that differ from their defaults), and ``from_document(s.document()) == s``. A derived run is
``with_({"integration.duration": 10.0})``: each changed key is checked against its ``Key``
(``keys.check``), never a dictionary edit. ``given`` holds the dotted keys the files and overrides
gave and ``with_`` set (for the warnings about settings without effect, and so that ``document``
gives what the files gave); it takes no part in comparisons.
"""

from __future__ import annotations

import dataclasses
import keyword
from typing import TYPE_CHECKING, Any, ClassVar

from jaxquad.config import identity
from jaxquad.config.keys import Key, ScenarioError, check
from jaxquad.config.schema import KIND_DEFAULTS, KINDED, SECTIONS

__all__ = ["Scenario", "Section", "attribute", "from_document"]

_KEY, _SECTION, _KIND = "key", "section", "kind"  # the metadata of a key's field, a nested section's, a kind's


def attribute(key: str) -> str:
    """The field name of scenario key ``key`` (``lambda`` -> ``lambda_``)."""
    return key + "_" if keyword.iskeyword(key) or hasattr(Section, key) else key


def _frozen(value):
    """A TOML value with its lists as tuples (a frozen section holds no mutable value)."""
    return tuple(_frozen(item) for item in value) if isinstance(value, list) else value


def _thawed(value):
    """A field value with its tuples as lists, as the file writes it."""
    return [_thawed(item) for item in value] if isinstance(value, tuple) else value


@dataclasses.dataclass(frozen=True)
class Section:
    """One table of a scenario: its keys as fields (``schema``), its nested tables as fields holding
    Sections. ``PATH`` is its dotted path ("" for the scenario), ``KIND`` the kind of a kinded table
    (None otherwise)."""

    PATH: ClassVar[str] = ""
    KIND: ClassVar[str | None] = None

    if TYPE_CHECKING:  # the fields are generated from the schema

        def __getattr__(self, name: str) -> Any: ...

    @classmethod
    def schema(cls) -> dict[str, Key]:
        """``{scenario key: Key}`` of this section's own keys, in the schema's order."""
        return {f.metadata[_KEY][0]: f.metadata[_KEY][1] for f in dataclasses.fields(cls) if _KEY in f.metadata}

    def value(self, key: str):
        """The value of this section's scenario key ``key``."""
        return getattr(self, attribute(key))

    def into(self, cls):
        """The dataclass ``cls`` whose fields are keys of this section, each given its value here (the
        ``[tune]`` keys make a ``studies.tuning.Settings``)."""
        return cls(**{f.name: self.value(f.name) for f in dataclasses.fields(cls)})

    def named(self, dotted: str) -> str:
        """How the user gave the key ``dotted`` of the scenario: the command-line option that set it
        (``given_as``), else the key itself; messages about it name it so."""
        return getattr(self, "given_as", {}).get(dotted, dotted)

    def section(self, path: str) -> Section:
        """The nested section at the dotted ``path`` below this one ("" is this one)."""
        node: Section = self
        for part in [p for p in path.split(".") if p]:
            node = getattr(node, attribute(part))
        return node

    def document(self, given: frozenset | None = None) -> dict:
        """This section as a file gives it: ``{key: value}`` with nested tables, each key that the
        files gave (``given``, dotted; the scenario's own by default) or that differs from its default,
        and no table left empty (nor one that only names the default kind)."""
        given = getattr(self, "given", frozenset()) if given is None else given
        out: dict = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if _SECTION in f.metadata:
                table = value.document(given)
                if table and table != {"kind": KIND_DEFAULTS.get(value.PATH)}:
                    out[value.PATH.rpartition(".")[2]] = table
            elif _KIND in f.metadata:
                out["kind"] = value
            elif _KEY in f.metadata:
                key, spec = f.metadata[_KEY]
                if value != _frozen(spec.default) or (f"{self.PATH}.{key}" if self.PATH else key) in given:
                    out[key] = _thawed(value)
        return out

    def with_(self, changes: dict) -> Section:
        """A copy with ``{"dotted.key": value}`` set (relative to this section); ScenarioError naming
        the key for a value that its Key does not accept, or a key the section does not have."""
        own: dict = {}
        nested: dict = {}
        for dotted, value in changes.items():
            head, _, rest = dotted.partition(".")
            if rest:
                nested.setdefault(head, {})[rest] = value
                continue
            key = self.schema().get(dotted) if dotted != "kind" else None
            full = f"{self.PATH}.{dotted}" if self.PATH else dotted
            if key is None:
                raise ScenarioError(f"{full} = {value!r}: not a key of [{self.PATH or 'scenario'}]")
            check(full, value, key)
            own[attribute(dotted)] = _frozen(value)
        for head, inner in nested.items():
            child = getattr(self, attribute(head), None)
            if not isinstance(child, Section):
                raise ScenarioError(f"{self.PATH + '.' if self.PATH else ''}{head}: not a section")
            own[attribute(head)] = child.with_(inner)
        if self.PATH == "":  # the scenario: the keys set are given from now on
            own["given"] = getattr(self, "given", frozenset()) | frozenset(changes)
        return dataclasses.replace(self, **own)


def _children(path: str) -> list:
    """The sections and groups directly inside ``path``, in the schema's order."""
    paths = [*SECTIONS, *KINDED]
    depth = path.count(".") + 1 if path else 0
    out: list = []
    for p in paths:
        parts = p.split(".")
        if p and (not path or p.startswith(path + ".")) and len(parts) > depth:
            child = ".".join(parts[: depth + 1])
            if child not in out:
                out.append(child)
    return out


def _class_name(path: str, kind: str | None) -> str:
    words = [w for part in [*path.split("."), kind or ""] for w in part.split("_") if w]
    return "".join(w[:1].upper() + w[1:] for w in words) or "Scenario"


_CLASSES: dict = {}  # (path, kind) -> Section class


def _class(path: str, kind: str | None = None) -> type:
    """The Section class of ``path`` (of kind ``kind``), made once."""
    if (path, kind) in _CLASSES:
        return _CLASSES[path, kind]
    own = KINDED[path][kind] if kind is not None else SECTIONS.get(path, {})
    fields: list = []
    if kind is not None:
        fields.append(("kind", str, dataclasses.field(default=kind, metadata={_KIND: True})))
    for name, key in own.items():
        assert name.isidentifier(), name
        metadata = {_KEY: (name, key)}
        fields.append((attribute(name), Any, dataclasses.field(default=_frozen(key.default), metadata=metadata)))
    for child in _children(path):
        default_kind = KIND_DEFAULTS.get(child) if child in KINDED else None
        factory = _class(child, default_kind) if child not in KINDED or default_kind else None
        field = dataclasses.field(default_factory=factory, metadata={_SECTION: True}) if factory else None
        fields.append(
            (attribute(child.rpartition(".")[2]), Section, field or dataclasses.field(metadata={_SECTION: True}))
        )
    if path == "":
        fields.append(("given", frozenset, dataclasses.field(default=frozenset(), compare=False, repr=False)))
        fields.append(("given_as", dict, dataclasses.field(default_factory=dict, compare=False, repr=False)))
    namespace = {"PATH": path, "KIND": kind, "__module__": __name__}
    cls = dataclasses.make_dataclass(
        _class_name(path, kind), fields, bases=(Section,), frozen=True, kw_only=True, namespace=namespace
    )
    _CLASSES[path, kind] = cls
    return cls


def _build(node: dict, path: str) -> Section:
    """The Section of the validated table ``node`` at ``path``."""
    kind = node.get("kind", KIND_DEFAULTS.get(path)) if path in KINDED else None
    cls: type[Section] = _class(path, kind)
    values: dict = {}
    for name in cls.schema():
        if name in node:
            values[attribute(name)] = _frozen(node[name])
    for child in _children(path):
        name = child.rpartition(".")[2]
        values[attribute(name)] = _build(node.get(name, {}), child)
    return cls(**values)


def from_document(doc: dict, given_as: dict | None = None) -> Scenario:
    """The Scenario of a validated document (``validate.validate``), remembering the keys it gives
    and, in ``given_as``, the keys that a command-line option gave (``{"montecarlo.samples": "--samples"}``)."""
    scenario = _build(doc, "")
    given = frozenset(identity.flat(doc))  # the dotted keys it gives
    return dataclasses.replace(scenario, given=given, given_as=dict(given_as or {}))  # type: ignore[call-arg]


if TYPE_CHECKING:
    Scenario = Section
else:
    Scenario = _class("")
