"""The ``[compare]`` settings of ``jaxquad compare``, checked, and the scenario of each table row.

Keys (``DEFAULTS``): ``controllers`` (``controller.kind`` values), ``scenarios`` (library names or
scenario files), ``samples`` (Monte Carlo samples per row), ``gains`` (``{kind: gains file}``: that
law gets a second, tuned row), ``log_every`` (steps between logged points of the own runs) and
``dir`` (the output directory).
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path
from typing import NamedTuple

from jaxquad.config import laws
from jaxquad.config import scenario as scenario_lib
from jaxquad.config.files import OUTPUT_DIRS
from jaxquad.config.keys import Key, check
from jaxquad.config.shown import shown, shown_path
from jaxquad.config.typed import Scenario

__all__ = ["DEFAULTS", "CompareError", "CompareSettings", "RowScenario", "row_scenarios", "settings"]

DEFAULTS = {
    "controllers": list(laws.LAWS),
    "scenarios": ["paper", "inverted", "pitched_over", "loop", "figure8_fast"],
    "samples": 256,
    "gains": {},
    "log_every": 10,
    "dir": OUTPUT_DIRS["compare"],
}


_DIR = Key("str", DEFAULTS["dir"], "-", "output directory of `jaxquad compare`")


class CompareError(ValueError):
    """A comparison setting that is not accepted; the message is one line naming it."""


@dataclasses.dataclass(frozen=True)
class CompareSettings:
    """Checked comparison settings (``settings``): the laws (``controller.kind`` values), the
    scenarios (library names or files), the Monte Carlo ``samples`` per row, the tuned ``gains``
    files by law (``((kind, path), ...)``), the logging step of the own runs, the output ``dir`` and
    the table's ``rows`` (``row_scenarios``: each row's Scenario, loaded once)."""

    controllers: tuple
    scenarios: tuple
    samples: int
    gains: tuple
    log_every: int
    dir: str
    rows: tuple = dataclasses.field(default=(), compare=False, repr=False)

    def table(self) -> dict:
        """The ``[compare]`` table of these settings (lists, a ``{kind: path}`` table), as
        ``comparison.json`` and ``run.json`` record them."""
        return {
            "controllers": list(self.controllers),
            "scenarios": list(self.scenarios),
            "samples": self.samples,
            "gains": dict(self.gains),
            "log_every": self.log_every,
            "dir": self.dir,
        }


class RowScenario(NamedTuple):
    """One table row: ``scenario`` (name or file), ``controller`` (kind), ``gains`` (``"default"`` or
    ``"tuned"``) and ``run``, its Scenario with ``montecarlo.samples`` set to the comparison's."""

    scenario: str
    controller: str
    gains: str
    run: Scenario


def _check_lists(out: dict, names: dict) -> None:
    """The laws, scenarios and gains files of the comparison: known, each once, and the scenarios of
    distinct names (``Path(name).stem`` names their rows, figures and studies)."""
    kinds = out["controllers"]
    if (
        not isinstance(kinds, list)
        or not kinds
        or any(not isinstance(k, str) or k not in laws.LAWS for k in kinds)
        or len(set(kinds)) < len(kinds)
    ):
        raise CompareError(
            f"{names['controllers']} = {shown(kinds)}: expected a non-empty list of distinct "
            f"{', '.join(shown(k) for k in laws.LAWS)}"
        )
    scenarios = out["scenarios"]
    if not isinstance(scenarios, list) or not scenarios or not all(isinstance(n, str) for n in scenarios):
        raise CompareError(
            f"{names['scenarios']} = {shown(scenarios)}: expected a non-empty list of library names "
            f"({', '.join(scenario_lib.builtin_names())}) or scenario files"
        )
    stems = [Path(name).stem for name in scenarios]
    for i, stem in enumerate(stems):
        if stem in stems[:i]:
            raise CompareError(
                f"{names['scenarios']}: {shown_path(scenarios[stems.index(stem)])} and {shown_path(scenarios[i])} "
                f"would share the rows, figures and studies named {shown(stem)}; expected scenarios of distinct names"
            )
    gains = out["gains"]
    if not isinstance(gains, dict) or any(k not in kinds or not isinstance(v, str) for k, v in gains.items()):
        raise CompareError(
            f'compare.gains = {shown(gains)}: expected a table {{kind = "gains.toml"}} whose '
            f"kinds are among compare.controllers = {shown(kinds)}"
        )


def settings(given: dict | None = None, given_as: dict | None = None) -> CompareSettings:
    """The comparison settings: ``DEFAULTS`` overlaid with ``given`` (a ``[compare]`` table),
    checked (CompareError or ScenarioError naming the key, before anything is compiled). A setting
    is named as in ``given_as`` (``{"scenarios": "--scenarios"}``: given by that option), else as
    ``compare.KEY``."""
    names = {key: f"compare.{key}" for key in DEFAULTS} | (given_as or {})
    out = {**copy.deepcopy(DEFAULTS), **(given or {})}
    unknown = sorted(set(out) - set(DEFAULTS))
    if unknown:
        raise CompareError(
            f"compare.{unknown[0]} = {shown(out[unknown[0]])}: unknown key; accepted keys: {', '.join(DEFAULTS)}"
        )
    _check_lists(out, names)
    for key in ("samples", "log_every"):
        if isinstance(out[key], bool) or not isinstance(out[key], int) or out[key] < 1:
            raise CompareError(f"{names[key]} = {shown(out[key])}: expected an integer >= 1")
    check(names["dir"], out["dir"], _DIR)
    checked = CompareSettings(
        tuple(out["controllers"]),
        tuple(out["scenarios"]),
        out["samples"],
        tuple(out["gains"].items()),
        out["log_every"],
        out["dir"],
    )
    # every scenario file, gains file and override must load
    return dataclasses.replace(checked, rows=tuple(row_scenarios(checked, names["scenarios"])))


def row_scenarios(config: CompareSettings, scenarios_as: str = "compare.scenarios") -> list:
    """The RowScenario of every table row of checked settings, in table order (scenario by scenario,
    each law with its default gains, then its tuned ones where ``gains`` names it); a scenario file
    that cannot be read is reported under ``scenarios_as``."""
    rows = []
    tuned = dict(config.gains)
    for name in config.scenarios:
        for kind in config.controllers:
            for label in ("default", "tuned") if kind in tuned else ("default",):
                gains = tuned[kind] if label == "tuned" else None
                overrides = [f"controller.kind='{kind}'", f"montecarlo.samples={config.samples}"]
                rows.append(
                    RowScenario(
                        name, kind, label, scenario_lib.load([name], overrides, gains=gains, option=scenarios_as)
                    )
                )
    return rows
