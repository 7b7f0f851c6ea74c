"""What identifies a run: one rule over a Scenario, for every record that compares runs.

A run's ``settings`` are the keys of its scenario's document (``Section.document``: what the
files gave and what differs from the defaults; a merged file before it is validated, for the
command line's first look at its output directory, gives the same) as dotted keys, less what only
says where and what to write (the ``[output]`` table and each command's ``dir``), plus the context
that changes its bits (the dtype; for a study the device count
and the XLA options). ``run.json`` (``app.run_dir``), a study's ``study.json`` and a tuning
checkpoint (``app.tune_study``) all record them, and ``fingerprint`` is their SHA-256: two runs
whose settings are equal give the same bits; the keys that differ are named by
``app.settings_diff.differences``.
"""

from __future__ import annotations

import hashlib
import json
from typing import TYPE_CHECKING

from jaxquad.config.files import OUTPUT_DIRS

if TYPE_CHECKING:  # typed imports the schema: the command line's first look reads a document only
    from jaxquad.config.typed import Scenario

__all__ = ["LOCATIONS", "fingerprint", "flat", "settings"]

# What says only where and what a command writes: not part of a run's settings.
LOCATIONS = ("output", *(f"{section}.dir" for section in OUTPUT_DIRS))


def flat(tree: dict, prefix: str = "") -> dict:
    """``{"section.key": value}`` of a nested dict (a table's keys under its dotted path)."""
    out = {}
    for key, value in tree.items():
        dotted = f"{prefix}.{key}" if prefix else str(key)
        if isinstance(value, dict) and value:
            out.update(flat(value, dotted))
        else:
            out[dotted] = value
    return out


def settings(scenario: Scenario | dict, **context) -> dict:
    """``{"section.key": value}`` of a run of ``scenario`` (or of its document: module docstring),
    JSON values, with ``context`` (``dtype="float32"``, ``xla_flags={...}``, ...) beside them, flat
    as well (``xla_flags.<option>``)."""
    document = scenario if isinstance(scenario, dict) else scenario.document()
    located = lambda key: any(key == where or key.startswith(where + ".") for where in LOCATIONS)
    kept = {key: value for key, value in flat(document).items() if not located(key)}
    # A TOML date or time (which no key accepts: validation refuses it next) shows as its text.
    return json.loads(json.dumps({**kept, **flat(context)}, default=str))


def fingerprint(settings: dict) -> str:
    """SHA-256 of a run's ``settings`` (canonical JSON)."""
    return hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()
