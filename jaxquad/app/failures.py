"""What a command prints when it stops for a reason the user did not ask for: an interrupt (Ctrl-C
or SIGTERM), a file it cannot write (a full disk, a file system made read-only) or an exception
no check foresaw. Each is one line on stderr; the traceback of an unforeseen exception goes to a
log file, whose path the line gives.

A command that can be resumed keeps a note of how far it got (``note``), which the interrupt line
and the line of a failed write end with. Run as a program, a command stops at once on SIGINT and
SIGTERM (``stop_at_once_on_interrupt``), even inside a long compiled computation: its files are
written atomically, so what it leaves is complete files and temporary ones that the next run deletes.
"""

from __future__ import annotations

import errno
import os
import signal
import sys
import tempfile
import threading
import time
import traceback
from pathlib import Path

__all__ = ["WriteError", "cannot_write", "internal_error", "interrupted", "note", "stop_at_once_on_interrupt"]

_STOPPING = (signal.SIGINT, signal.SIGTERM)  # the signals that stop a command with the interrupt line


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


def interrupted(command: str, signum: int = signal.SIGINT) -> int:
    """Print ``jaxquad COMMAND: interrupted`` (SIGINT) or ``jaxquad COMMAND: stopped by SIGTERM`` and
    the note (``note``) on stderr; returns the exit code a shell reports for the signal, 128 + its number."""
    text = _progress["note"]
    how = "interrupted" if signum == signal.SIGINT else f"stopped by {signal.Signals(signum).name}"
    print(f"\njaxquad {command}: {how}" + (f" {text}" if text else ""), file=sys.stderr, flush=True)
    return 128 + signum


class WriteError(OSError):
    """A file that could not be written (a full disk, a file system made read-only, no permission);
    ``filename`` is the path that was to be written, ``errno`` and ``strerror`` say why. Raised by
    the atomic writes of ``jaxquad.app.io``."""


# What to do about a write that failed, by errno; a failure of another errno is an internal error.
_REMEDIES = {
    errno.ENOSPC: "free space on its file system",
    errno.EDQUOT: "free space within your disk quota",
    errno.EROFS: "make its file system writable (it is mounted read-only)",
    errno.EACCES: "give write permission there",
    errno.EPERM: "give write permission there",
}


def cannot_write(command: str, err: OSError) -> int:
    """Print ``jaxquad COMMAND: cannot write PATH: REASON; WHAT TO DO`` on stderr for a write that
    failed (``err.filename`` is the file's path), with the note (``note``) that tells where to
    resume; returns the exit code 1. An OSError of an errno that no user can remedy, or without
    a path, is an internal error (``internal_error``)."""
    if err.errno not in _REMEDIES or not err.filename:
        return internal_error(command, err)
    text = _progress["note"]
    then = f"; stopped {text}" if text else ", then run the command again"
    reason = err.strerror or os.strerror(err.errno)
    print(
        f"jaxquad {command}: cannot write {str(err.filename)!r}: {reason}; {_REMEDIES[err.errno]}{then}",
        file=sys.stderr,
        flush=True,
    )
    return 1


def stop_at_once_on_interrupt(command: str) -> None:
    """Make SIGINT and SIGTERM end this process at once with the interrupt line (``interrupted``)
    and the exit code 128 + the signal's number. The signals are blocked in this thread, and so in
    every thread started after (JAX's), and awaited by a thread of its own; call it before JAX
    starts its backend."""
    signal.pthread_sigmask(signal.SIG_BLOCK, set(_STOPPING))

    def wait() -> None:
        signum = signal.sigwait(set(_STOPPING))
        os._exit(interrupted(command, signum))

    threading.Thread(target=wait, name="jaxquad-interrupt", daemon=True).start()
