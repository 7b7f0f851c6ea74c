"""The size of what a run keeps in memory, estimated before anything is compiled.

A run whose logged trajectory or results would take more than half of this machine's memory is
refused with one line that gives the estimate and the keys that reduce it.
"""

from __future__ import annotations

import os

from jaxquad.config.scenario import ScenarioError

__all__ = ["TooLargeError", "check_fits", "machine_bytes"]

_SHARE = 0.5  # the part of the machine's memory that a run's results may take


class TooLargeError(ScenarioError):
    """A run whose results would not fit in memory (settings too large for this machine); the message is one line."""


def machine_bytes() -> int:
    """This machine's physical memory [bytes]."""
    return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


def _size(nbytes: float) -> str:
    for unit, scale in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if nbytes >= scale:
            return f"{nbytes / scale:.3g} {unit}"
    return f"{nbytes:.0f} B"


def check_fits(what: str, nbytes: float, advice: str) -> None:
    """TooLargeError when ``what`` (e.g. "the logged trajectory, 10⁹ records") takes ``nbytes``,
    more than half of the machine's memory; ``advice`` says how to reduce it."""
    total = machine_bytes()
    if nbytes > _SHARE * total:
        raise TooLargeError(
            f"{what} would take about {_size(nbytes)}, more than half of this machine's {_size(total)} of "
            f"memory; {advice}"
        )
