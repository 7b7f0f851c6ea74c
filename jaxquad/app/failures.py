"""What a command prints when it stops for a reason the user did not ask for: an interrupt (Ctrl-C)
or an exception no check foresaw. Either is one line on stderr; the traceback of an unforeseen
exception goes to a log file, whose path the line gives."""

from __future__ import annotations

import os
import sys
import tempfile
import time
import traceback
from pathlib import Path

__all__ = ["INTERRUPTED", "internal_error", "interrupted"]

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


def interrupted(command: str, detail: str = "") -> int:
    """Print ``jaxquad COMMAND: interrupted`` (and ``detail``) on stderr; returns the exit code 130."""
    print(f"\njaxquad {command}: interrupted" + (f" {detail}" if detail else ""), file=sys.stderr)
    return INTERRUPTED
