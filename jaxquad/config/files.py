"""Scenario files: the built-in default and the library, reading TOML, overlaying and ``--set`` overrides.

A scenario is the built-in "paper" scenario (``jaxquad/config/scenarios/paper.toml``) overlaid with a
user's file (or a scenario of the library ``jaxquad/config/scenarios/``, by name), a gains file and
``--set section.key=value`` overrides, in that order (``merged``); ``jaxquad.config.scenario.load``
validates the result. This module imports nothing of JAX nor of the schema, so that the command
line can find and check a run's output directory (``output_dir``) before JAX is imported.

What a scenario may be is limited here, so that it is refused before JAX is imported too
(``limits``): a regular UTF-8 file of at most ``limits.FILE_BYTES``, tables and arrays nested at most
``limits.DEPTH`` deep, strings and arrays of bounded length, numbers that a 64-bit float holds; and a
gains file (``--gains``) holds gains only (``gain_keys``), of the law the scenario flies.
"""

from __future__ import annotations

import copy
import os
import stat
import tomllib
from importlib import resources

from jaxquad.config import limits
from jaxquad.config.gain_keys import LAW_SECTIONS, file_keys
from jaxquad.config.keys import ScenarioError
from jaxquad.config.shown import shown, shown_key, shown_path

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
OUTPUT_DIRS = {
    "output": "runs/paper",
    "montecarlo": "runs/montecarlo",
    "tune": "runs/tune",
    "compare": "runs/compare",
    "worst_case": "runs/worst-case",
}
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


def _file_text(path) -> str:
    """The text of the regular file at ``path``, at most ``limits.FILE_BYTES`` of UTF-8 (LimitError
    otherwise; opened without blocking, as a pipe with no writer would)."""
    with open(os.open(path, os.O_RDONLY | os.O_NONBLOCK), "rb") as handle:
        mode = os.fstat(handle.fileno()).st_mode
        if stat.S_ISDIR(mode):
            raise IsADirectoryError
        if not stat.S_ISREG(mode):
            raise limits.LimitError(f"not a regular file (a {limits.file_type(mode)}); expected a TOML file")
        data = handle.read(limits.FILE_BYTES + 1)
    if len(data) > limits.FILE_BYTES:
        raise limits.LimitError(
            f"larger than the {limits.FILE_BYTES} bytes (1 MiB) a scenario file may hold; expected a TOML file"
        )
    return data.decode("utf-8")


def read(path, option: str) -> dict:
    """A TOML file, or the library scenario of that name when no such file exists; ScenarioError
    naming ``option`` (the command-line option or key that gave ``path``) for anything else, and for
    a file beyond the limits of a scenario (``limits``)."""
    shown_as = f"{option} = {shown_path(path)}"
    try:
        library = not os.path.lexists(path) and str(path) in builtin_names()  # a broken link is a file
        doc = limits.parsed(_library(str(path)) if library else _file_text(path))
        limits.check(doc, f"in {option} {shown_path(path)}")
        return doc
    except FileNotFoundError:
        raise ScenarioError(
            f"{shown_as}: no such file, nor a library scenario (one of {', '.join(builtin_names())})"
        ) from None
    except IsADirectoryError:
        raise ScenarioError(f"{shown_as}: is a directory; expected a TOML file") from None
    except UnicodeDecodeError:
        raise ScenarioError(f"{shown_as}: not UTF-8 text; expected a TOML file (UTF-8)") from None
    except OSError as err:
        raise ScenarioError(f"{shown_as}: cannot be read ({err.strerror}); expected a readable TOML file") from None
    except limits.LimitError as err:
        raise ScenarioError(f"{shown_as}: {err}") from None
    except ScenarioError:  # limits.check's, naming the key
        raise
    except ValueError as err:  # tomllib.TOMLDecodeError, or an integer of more than 4300 digits
        raise ScenarioError(f"{shown_as}: not valid TOML ({limits.excerpt(str(err))})") from None


def _parse_value(item: str, text: str):
    """The TOML value of one ``--set`` (``item``), or ``text`` itself when it is a bare word."""
    try:
        parsed = limits.parsed(f"v = {text}")
    except limits.LimitError as err:
        raise ScenarioError(f"--set {shown(item)}: {err}") from None
    except ValueError:
        return text  # a bare word is a string
    if list(parsed) != ["v"]:  # "1\nvehicle.gravity = 3" would set a second key
        raise ScenarioError(f"--set {shown(item)}: expected one TOML value after '='")
    return parsed["v"]


def _override_items(overrides) -> list:
    """The ``--set`` strings of ``overrides``: a list of them, or a single one (as a single path
    is one file); ScenarioError for anything else."""
    if isinstance(overrides, str):
        return [overrides]
    if isinstance(overrides, (bytes, dict)) or not hasattr(overrides, "__iter__"):
        raise ScenarioError(f"overrides = {shown(overrides)}: expected a list of 'section.key=value' strings")
    items = list(overrides)
    for item in items:
        if not isinstance(item, str):
            raise ScenarioError(f"--set {shown(item)}: expected a string section.key=value")
    return items


def apply_overrides(doc: dict, overrides) -> dict:
    """Apply ``"section.key=value"`` strings (the value in TOML syntax; a single string is one
    override) to a scenario dict (returns a new dict)."""
    for item in _override_items(overrides):
        if len(item) > limits.FILE_BYTES:
            raise ScenarioError(
                f"--set {shown(item)}: longer than the {limits.FILE_BYTES} characters a scenario file may hold"
            )
        if "=" not in item:
            raise ScenarioError(f"--set {shown(item)}: expected section.key=value")
        dotted, text = item.split("=", 1)
        if not all(part.strip() for part in dotted.split(".")):
            raise ScenarioError(
                f"--set {shown(item)}: the key {shown(dotted.strip())} is empty or has an empty part; "
                "expected section.key=value"
            )
        path, _, key = dotted.strip().rpartition(".")
        update: dict = {}
        section(update, path, create=True)[key] = _parse_value(item, text.strip())
        limits.check(update, "in --set")
        doc = overlay(doc, update)
    return doc


def _check_gains(gains: dict, doc: dict, file) -> None:
    """The gains file ``file`` (read as ``gains``) holds gain keys only (``gain_keys.file_keys``), at
    least one, of the sections of the law that ``doc`` (the merged scenario) flies."""
    given_as = f"--gains {shown_path(file)}"
    sections = sorted({section for keys in LAW_SECTIONS.values() for section in keys})
    of_sections = f"the gains of {', '.join(f'[{s}]' for s in sections)}"
    not_a_gain = f"not a gain; a gains file holds only {of_sections}"
    for name, value in gains.items():
        if name != "controller" or not isinstance(value, dict):
            raise ScenarioError(f"{shown_key(name)} = {shown(value)} (in {given_as}): {not_a_gain}")
    given = {f"controller.{shown_key(name)}": table for name, table in gains.get("controller", {}).items()}
    for path, table in given.items():
        if path not in sections or not isinstance(table, dict):
            raise ScenarioError(f"{path} = {shown(table)} (in {given_as}): {not_a_gain}")
        for key, value in table.items():
            if key not in file_keys(path):
                raise ScenarioError(
                    f"{path}.{shown_key(key)} = {shown(value)} (in {given_as}): not a gain; the gains of [{path}] are "
                    f"{', '.join(file_keys(path))}"
                )
    given = {path: table for path, table in given.items() if table}
    if not given:
        raise ScenarioError(f"--gains = {shown_path(file)}: holds no gains; expected {of_sections}")
    kind = section(doc, "controller").get("kind")
    for path, table in given.items():
        if kind in LAW_SECTIONS and path not in LAW_SECTIONS[kind]:  # a kind that is none: the schema's error
            key, value = next(iter(table.items()))
            raise ScenarioError(
                f"{path}.{shown_key(key)} = {shown(value)} (in {given_as}): controller.kind = {shown(kind)} has "
                f"no such gain; its gains are in {', '.join(LAW_SECTIONS[kind])}"
            )


def merged(path=None, overrides=(), gains=None, option: str = "--config") -> dict:
    """A scenario as given, not validated: the built-in default, overlaid with the TOML file at
    ``path`` (if any; a list of paths overlays each in turn, later ones over earlier ones), then
    with the gains file ``gains`` (a scenario fragment such as ``jaxquad tune``'s gains.toml, which
    holds gains only, of the law the scenario flies) and with ``overrides`` (strings
    ``"section.key=value"``, the value in TOML syntax; a single string is one override, as a single
    path is one file). A file that cannot be read is reported under ``option``, the name the user
    gave it by."""
    doc = default_scenario()
    paths = [] if path is None else list(path) if isinstance(path, (list, tuple)) else [path]
    for file in paths:
        doc = overlay(doc, read(file, option))
    gains_doc = read(gains, "--gains") if gains is not None else None
    if gains_doc is not None:
        doc = overlay(doc, gains_doc)
    doc = apply_overrides(doc, overrides)
    if gains_doc is not None:
        _check_gains(gains_doc, doc, gains)
    limits.check_name(doc)
    return doc
