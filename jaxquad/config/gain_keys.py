"""The gains of each control law by the names of their scenario keys, generated from the laws'
declarations (``controllers.gain_spec``): the schema's keys of each gains section, what
``[tune.bounds]`` can name, what ``[montecarlo]`` can disperse and what a gains file (``jaxquad tune``'s
gains.toml) may hold. This module imports nothing of JAX, so that a gains file is checked before JAX
is imported.

A gain's name is unique across laws (``theta``, ``k_R``, ``lambda``); a ratio gain (c = c1/c2) is
named by its key in ``[tune.bounds]`` and given in a scenario file by the keys of its ratio.
"""

from __future__ import annotations

from jaxquad.config.keys import Key
from jaxquad.controllers import euler_fts_gains, pid_gains, qabc_gains, qasmc_gains, se3_gains
from jaxquad.controllers.gain_spec import Gain, GainTable, ScenarioKey

__all__ = ["DECLARED", "DISPERSIBLE", "LAW_SECTIONS", "TUNABLE", "declared", "file_keys", "key_of", "schema_keys"]

# The declaration of each section of gains: section -> GainTable.
DECLARED: dict[str, GainTable] = {
    "controller.position": qabc_gains.POSITION,
    "controller.attitude": qasmc_gains.ATTITUDE,
    "controller.euler": euler_fts_gains.EULER,
    "controller.se3": se3_gains.SE3,
    "controller.pid": pid_gains.PID,
}

# Gains that `[tune.bounds]` can name -> the section of their scenario key: a key given there is tuned
# within [low, high] (high may be inf), when it is a gain of the scenario's controller.kind.
TUNABLE = {gain.key: section for section, table in DECLARED.items() for gain in table.gains() if gain.tunable}

# Gains that `[montecarlo.<section>.<key>]` can disperse, by section.
DISPERSIBLE = {
    section: tuple(gain.key for gain in table.gains() if gain.dispersible) for section, table in DECLARED.items()
}

# The sections of each law's gains and options, by ``controller.kind``.
LAW_SECTIONS = {
    "qabc_qasmc": ("controller.position", "controller.attitude"),
    "euler_fts": ("controller.position", "controller.euler"),
    "se3": ("controller.se3",),
    "pid": ("controller.pid",),
}


def key_of(entry: ScenarioKey) -> Key:
    """The scenario Key of a declared gain or file key (a ratio gain's: the range of its quotient)."""
    return Key(
        entry.type, entry.default, entry.unit, entry.doc, low=entry.low, high=entry.high, open_low=entry.open_low
    )


def schema_keys(section: str) -> dict:
    """``{key: Key}`` of a section's gains as the scenario file gives them, in the declaration's order
    (a ratio gain as the keys of its ratio, where the declaration places them)."""
    return {
        entry.key: key_of(entry)
        for entry in DECLARED[section]
        if not (isinstance(entry, Gain) and entry.ratio is not None)
    }


def declared(section: str, key: str) -> Gain:
    """The declared gain whose scenario key is ``key``."""
    return next(gain for gain in DECLARED[section].gains() if gain.key == key)


def file_keys(section: str) -> tuple:
    """The keys of ``section`` that a gains file may give: its tunable gains, a ratio as its two keys."""
    gains = (declared(section, name) for name, owner in TUNABLE.items() if owner == section)
    return tuple(part.key for gain in gains for part in (gain.ratio if gain.ratio is not None else (gain,)))
