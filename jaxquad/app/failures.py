"""What a command prints when it stops for a reason the user did not ask for: an interrupt (Ctrl-C)
or an exception no check foresaw. Either is one line on stderr; the traceback of an unforeseen
exception goes to a log file, whose path the line gives.

A command that can be resumed keeps a note of how far it got (``note``), which the interrupt line
ends with. Run as a program, a command stops at once on SIGINT (``stop_at_once_on_interrupt``),
even inside a long compiled computation: its files are written atomically, so what it leaves is
complete files and temporary ones that the next run deletes.
"""

from __future__ import annotations

import os
import signal
import sys
import tempfile
import threading
import time
import traceback
from pathlib import Path

__all__ = ["INTERRUPTED", "internal_error", "interrupted", "note", "stop_at_once_on_interrupt"]

INTERRUPTED = 130  # the exit code of a command stopped by SIGINT (128 + 2), as a shell reports it


def _log_path(command: str) -> Path:
    """A new file for the traceback of ``command``, in the system's temporary directory."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return Path(tempfile.gettempdir()) / f"jaxquad-{command}-{stamp}-{os.getpid()}.log"


def internal_error(command: str, err: BaseException) -> int:
    """Write the traceback of ``err`` to a log file and print ``jaxquad COMMAND: internal error: ...``
    with its path on stderr; returns the exit code 1."""
    text = "".join(traceback.format_exception(err))
    message = " ".join(str(err).split()) or "(no message)"
    try:
        path = _log_path(command)
        path.write_text(text)
        where = f"traceback written to {path}"
    except OSError as log_err:  # no temporary directory to write to: the line must still come
        where = f"no traceback written ({log_err.strerror})"
    print(f"jaxquad {command}: internal error: {type(err).__name__}: {message}; {where}", file=sys.stderr)
    return 1


_progress = {"note": ""}  # how far the running command got, for the interrupt line


def note(text: str) -> None:
    """Keep ``text`` (e.g. ``after chunk 3 of 8; resume with: ...``) for the interrupt line."""
    _progress["note"] = text


def interrupted(command: str) -> int:
    """Print ``jaxquad COMMAND: interrupted`` and the note (``note``) on stderr; returns the exit code 130."""
    text = _progress["note"]
    print(f"\njaxquad {command}: interrupted" + (f" {text}" if text else ""), file=sys.stderr, flush=True)
    return INTERRUPTED


def stop_at_once_on_interrupt(command: str) -> None:
    """Make SIGINT end this process at once with the interrupt line and exit code 130. The signal is
    blocked in this thread, and so in every thread started after (JAX's), and awaited by a thread
    of its own; call it before JAX starts its backend."""
    signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})

    def wait() -> None:
        signal.sigwait({signal.SIGINT})
        interrupted(command)
        os._exit(INTERRUPTED)

    threading.Thread(target=wait, name="jaxquad-interrupt", daemon=True).start()
