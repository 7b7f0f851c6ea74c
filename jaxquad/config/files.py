"""Scenario files: the built-in default and the library, reading TOML, overlaying and ``--set`` overrides.

A scenario is the built-in "paper" scenario (``jaxquad/config/scenarios/paper.toml``) overlaid with a
user's file (or a scenario of the library ``jaxquad/config/scenarios/``, by name), a gains file and
``--set section.key=value`` overrides, in that order (``merged``); ``jaxquad.config.scenario.load``
validates the result. This module imports nothing of JAX nor of the schema, so that the command
line can find and check a run's output directory (``output_dir``) before JAX is imported.
"""

from __future__ import annotations

import copy
import os
import tomllib
from importlib import resources

from jaxquad.config.keys import ScenarioError

__all__ = [
    "KIND_IS_A_KEY",
    "OUTPUT_DIRS",
    "apply_overrides",
    "builtin_names",
    "default_scenario",
    "merged",
    "output_dir",
    "overlay",
    "read",
    "section",
]

# The default output directory of each command, by the section whose ``dir`` key gives it.
OUTPUT_DIRS = {"output": "runs/paper", "montecarlo": "runs/montecarlo", "tune": "runs/tune", "compare": "runs/compare"}
# Tables whose ``kind`` is one of their keys (the control law), not the choice of their other keys.
KIND_IS_A_KEY = ("controller",)


def section(doc: dict, path: str, create: bool = False):
    """The table at the dotted ``path`` of ``doc`` ({} where absent; ``create``: add the missing tables)."""
    node = doc
    for part in [p for p in path.split(".") if p]:
        if create:
            node = node.setdefault(part, {})
        else:
            node = node.get(part, {}) if isinstance(node, dict) else {}
    return node


def output_dir(doc: dict, path: str) -> str | None:
    """The output directory that section ``path`` of a scenario dict (``output``, ``montecarlo``,
    ``tune``, ``compare``) gives, or its default; None when it is given as anything but a string."""
    node = section(doc, path)
    value = node.get("dir", OUTPUT_DIRS[path]) if isinstance(node, dict) else None
    return value if isinstance(value, str) else None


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
    """Deep-merge ``update`` into a copy of ``base``; a section whose ``kind`` changes restarts empty
    (except those of ``KIND_IS_A_KEY``)."""
    out = copy.deepcopy(base)
    for key, value in update.items():
        full = f"{path}.{key}" if path else key
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            if full not in KIND_IS_A_KEY and "kind" in value and value["kind"] != out[key].get("kind"):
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
        if not os.path.lexists(path) and str(path) in builtin_names():  # a broken link is a file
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


def merged(path=None, overrides=(), gains=None, option: str = "--config") -> dict:
    """A scenario as given, not validated: the built-in default, overlaid with the TOML file at
    ``path`` (if any; a list of paths overlays each in turn, later ones over earlier ones), then
    with the gains file ``gains`` (a scenario fragment such as ``jaxquad tune``'s gains.toml) and
    with ``overrides`` (strings ``"section.key=value"``, the value in TOML syntax). A file that
    cannot be read is reported under ``option``, the name the user gave it by."""
    doc = default_scenario()
    paths = [] if path is None else list(path) if isinstance(path, (list, tuple)) else [path]
    for given_as, file in [(option, p) for p in paths] + [("--gains", gains)]:
        if file is not None:
            doc = overlay(doc, read(file, given_as))
    return apply_overrides(doc, overrides)
