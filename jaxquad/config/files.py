"""Scenario files: the built-in default and the library, reading TOML, overlaying and ``--set`` overrides.

A scenario is the built-in "paper" scenario (``jaxquad/config/scenarios/paper.toml``) overlaid with a
user's file (or a scenario of the library ``jaxquad/config/scenarios/``, by name), a gains file and
``--set section.key=value`` overrides, in that order; ``load`` validates the result.
"""

from __future__ import annotations

import copy
import tomllib
from importlib import resources
from pathlib import Path

from jaxquad.config.keys import ScenarioError
from jaxquad.config.lookup import section
from jaxquad.config.schema import KINDED
from jaxquad.config.validate import validate

__all__ = ["apply_overrides", "builtin_names", "default_scenario", "load", "overlay", "read"]


def _library(name: str) -> str:
    return resources.files("jaxquad.config").joinpath(f"scenarios/{name}.toml").read_text()


def default_scenario() -> dict:
    """The built-in "paper" scenario as a dict."""
    return tomllib.loads(_library("paper"))


def builtin_names() -> tuple:
    """Names of the scenario library (``jaxquad/config/scenarios/NAME.toml``), usable wherever a file is."""
    return tuple(
        sorted(
            f.name[:-5]
            for f in resources.files("jaxquad.config").joinpath("scenarios").iterdir()
            if f.name.endswith(".toml")
        )
    )


def overlay(base: dict, update: dict, path: str = "") -> dict:
    """Deep-merge ``update`` into a copy of ``base``; a section whose ``kind`` changes restarts empty."""
    out = copy.deepcopy(base)
    for key, value in update.items():
        full = f"{path}.{key}" if path else key
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            if full in KINDED and "kind" in value and value["kind"] != out[key].get("kind"):
                out[key] = copy.deepcopy(value)
            else:
                out[key] = overlay(out[key], value, full)
        else:
            out[key] = copy.deepcopy(value)
    return out


def read(path, option: str) -> dict:
    """A TOML file, or the library scenario of that name when no such file exists; ScenarioError
    naming ``option`` (the command-line option or key that gave ``path``) for anything else."""
    shown = f"{option} = {str(path)!r}"
    try:
        if not Path(path).exists() and str(path) in builtin_names():
            return tomllib.loads(_library(str(path)))
        with open(path, "rb") as handle:
            return tomllib.load(handle)
    except FileNotFoundError:
        raise ScenarioError(
            f"{shown}: no such file, nor a library scenario (one of {', '.join(builtin_names())})"
        ) from None
    except IsADirectoryError:
        raise ScenarioError(f"{shown}: is a directory; expected a TOML file") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"{shown}: not UTF-8 text; expected a TOML file (UTF-8)") from None
    except OSError as err:
        raise ScenarioError(f"{shown}: cannot be read ({err.strerror}); expected a readable TOML file") from None
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"{shown}: not valid TOML ({err})") from None


def _parse_value(text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word is a string


def apply_overrides(doc: dict, overrides) -> dict:
    """Apply ``"section.key=value"`` strings (the value in TOML syntax) to a scenario dict (returns a new dict)."""
    for item in overrides:
        if "=" not in item:
            raise ScenarioError(f"--set {item!r}: expected section.key=value")
        dotted, text = item.split("=", 1)
        if not all(part.strip() for part in dotted.split(".")):
            raise ScenarioError(
                f"--set {item!r}: the key {dotted.strip()!r} is empty or has an empty part; expected section.key=value"
            )
        path, _, key = dotted.strip().rpartition(".")
        update: dict = {}
        section(update, path, create=True)[key] = _parse_value(text.strip())
        doc = overlay(doc, update)
    return doc


def load(path=None, overrides=(), gains=None, option: str = "--config") -> dict:
    """Read a scenario: the built-in default, overlaid with the TOML file at ``path`` (if any; a list
    of paths overlays each in turn, later ones over earlier ones), then with the gains file
    ``gains`` (a scenario fragment such as ``jaxquad tune``'s gains.toml) and with ``overrides``
    (strings ``"section.key=value"``, the value in TOML syntax). Validated. A file that cannot be
    read is reported under ``option``, the name the user gave it by."""
    doc = default_scenario()
    paths = [] if path is None else list(path) if isinstance(path, (list, tuple)) else [path]
    for given_as, file in [(option, p) for p in paths] + [("--gains", gains)]:
        if file is not None:
            doc = overlay(doc, read(file, given_as))
    doc = apply_overrides(doc, overrides)
    validate(doc)
    return doc
