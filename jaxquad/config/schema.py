"""The scenario file's keys, all sections together: type, unit, default and accepted values, stated once.

``validate`` checks a scenario against these tables, and the scenario-file reference is generated from
them (``jaxquad.config.reference.markdown``), so the reference cannot drift from the code. The tables
come from one module each: the sections with fixed keys (``sections``), the kinded ones, whose keys
depend on their ``kind`` (``kinds``), the Monte Carlo study (``montecarlo_sections``) and gain tuning
(``tune_sections``) and the worst-case search (``worst_case_sections``); the laws and their gains are ``laws``.
"""

from __future__ import annotations

from jaxquad.config.keys import Key
from jaxquad.config.kinds import KINDED as _SCENARIO_KINDED
from jaxquad.config.laws import LAW_SECTIONS, TUNABLE
from jaxquad.config.montecarlo_sections import (
    DISPERSED,
    DISTRIBUTIONS,
    MONTECARLO_KINDED,
    MONTECARLO_SECTIONS,
    OFFSET_GROUPS,
    RANKING_METRICS,
)
from jaxquad.config.sections import SCENARIO_SECTIONS
from jaxquad.config.tune_sections import TUNE_SECTIONS
from jaxquad.config.worst_case_sections import WORST_CASE_SECTIONS

__all__ = [
    "DISPERSED",
    "DISTRIBUTIONS",
    "KINDED",
    "KIND_DEFAULTS",
    "LAW_SECTIONS",
    "OFFSET_GROUPS",
    "RANKING_METRICS",
    "SECTIONS",
    "TUNABLE",
    "Key",
]

# Sections with fixed keys: section -> {key: Key} ("" is the top level).
SECTIONS = {**SCENARIO_SECTIONS, **MONTECARLO_SECTIONS, **TUNE_SECTIONS, **WORST_CASE_SECTIONS}
# Sections whose keys depend on their "kind": section -> {kind: {key: Key}}.
KINDED = {**_SCENARIO_KINDED, **MONTECARLO_KINDED}
# Kinded sections that may omit their kind -> the kind they have then (a distribution: "fixed").
KIND_DEFAULTS = dict.fromkeys(MONTECARLO_KINDED, "fixed")
