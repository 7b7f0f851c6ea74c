"""A command's progress line on stderr, readable both on a terminal and in a log file.

On a terminal each ``Line.show`` redraws the line in place (``\\r``). Anywhere else (a log file, a
pipe) ``\\r`` would pile every update into one long line, so ``show`` writes a full line instead, at
most one every ``INTERVAL`` seconds: the first update, then the first one ``INTERVAL`` seconds or more
after the last line written; ``end`` (or ``show(..., last=True)``) writes the last update if it was
held back, so the final state is always there. ``note`` writes a line that stays (a validation
result, a warning) in both cases, below the progress as it stands.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

__all__ = ["INTERVAL", "Line"]

INTERVAL = 5.0  # [s] between two progress lines written to a stream that is not a terminal


class Line:
    """The progress line of one command on ``stream`` (None: ``sys.stderr`` when the line is written),
    timed by ``clock`` [s] (module docstring)."""

    def __init__(self, stream=None, clock: Callable[[], float] = time.monotonic):
        self._stream, self._clock = stream, clock
        self._written: float | None = None  # the clock when the last line was written (not a terminal)
        self._held: str | None = None  # the latest update not written yet (not a terminal)
        self._shown = 0  # characters of the line on the terminal now (0: none)

    @property
    def stream(self):
        return sys.stderr if self._stream is None else self._stream

    def _terminal(self) -> bool:
        isatty = getattr(self.stream, "isatty", None)
        return bool(isatty and isatty())

    def show(self, text: str, last: bool = False) -> None:
        """``text`` as the progress now; ``last``: the final update (``end``)."""
        if self._terminal():
            self.stream.write("\r" + text.ljust(self._shown))
            self.stream.flush()
            self._shown = len(text)
        elif self._written is None or self._clock() - self._written >= INTERVAL:
            self._write(text)
        else:
            self._held = text
        if last:
            self.end()

    def end(self) -> None:
        """End the progress line: on a terminal, move below it; elsewhere, write the last update if
        it was held back."""
        if self._shown:
            self.stream.write("\n")
            self.stream.flush()
            self._shown = 0
        elif self._held is not None:
            self._write(self._held)

    def note(self, text: str) -> None:
        """A line that stays, below the progress as it stands (which the next ``show`` continues)."""
        self.end()
        self.stream.write(text + "\n")
        self.stream.flush()

    def _write(self, text: str) -> None:
        self.stream.write(text + "\n")
        self.stream.flush()
        self._written, self._held = self._clock(), None
