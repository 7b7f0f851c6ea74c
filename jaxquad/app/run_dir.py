"""The output directory of a command, checked before anything is compiled.

A command's directory holds one run, marked by ``run.json``: the command, the jaxquad version, the
run's settings (``config.identity.settings``) and whether it finished. ``prepare`` refuses, with one line naming
the directory and what to do, a path that is a file or cannot be written, a directory holding
files that git tracks (the project's committed results: never replaced), files of no run, a run
of another command, and a run of the same command with other settings or from another version. A
run of the same command and settings is continued where the command resumes, else refused.
``overwrite`` empties the directory of the earlier run first, so that no file of it stays beside
the new results. An unfinished run that holds nothing to continue from (a
start that failed) is cleared without asking. Temporary files of interrupted atomic writes are
deleted. ``check`` makes the same checks without changing anything, so that the command line can
refuse an output directory before it imports JAX.
"""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from jaxquad import __version__
from jaxquad.app import io
from jaxquad.app.settings_diff import differences

__all__ = ["MARKER", "PROGRESS", "RunDirError", "check", "finished", "prepare"]

MARKER = "run.json"
# The entries of an unfinished run, by command, that hold results to continue from (``prepare``'s ``progress``).
PROGRESS = {
    "montecarlo": ("chunks",),
    "tune": ("checkpoint.npz", "rounds.pkl"),
    "compare": ("studies",),
    "worst-case": ("checkpoint.pkl",),
}
_AGAIN = "pass --overwrite to replace it"


class RunDirError(ValueError):
    """An output location that a command cannot use; the message is one line."""


_NAME_MAX, _PATH_MAX = 255, 4096  # Linux's limits, in bytes, of a file name and of a path (with its NUL)
_ROOM = 64  # bytes that a command's own paths inside its directory take (``chunks/.chunk_000000.npz.XXXXXXXX.tmp``)
# A longer path is shown by its start and its end: one too long to be a file name, not a deep but ordinary one
# (a pytest or home directory's path runs to about 150 characters).
_SHOWN = 240


def _excerpt(text: str) -> str:
    """``text``, or its start and end with the count of characters left out when it is longer than ``_SHOWN``."""
    if len(text) <= _SHOWN:
        return text
    return f"{text[:40]}...({len(text) - 70} characters)...{text[-30:]}"


def _check_path(out: Path, shown: str, option: str) -> None:
    """RunDirError where ``out`` cannot name a directory: a name longer than ``_NAME_MAX`` bytes, a
    path longer than ``_PATH_MAX`` less ``_ROOM``, or a symbolic link on the way that loops or
    points to nothing."""
    absolute = Path(os.path.abspath(out))
    if (size := max(len(os.fsencode(name)) for name in absolute.parts)) > _NAME_MAX:
        raise RunDirError(
            f"{shown}: holds a name of {size} bytes, longer than the {_NAME_MAX} a file name may have; "
            f"choose another {option}"
        )
    if (size := len(os.fsencode(str(absolute)))) > _PATH_MAX - 1 - _ROOM:
        raise RunDirError(
            f"{shown}: is {size} bytes long as an absolute path, longer than the {_PATH_MAX - 1 - _ROOM} that leave "
            f"room for the files in it; choose a shorter {option}"
        )
    link = next(p for p in (absolute, *absolute.parents) if os.path.lexists(p))  # the nearest that exists
    try:
        os.stat(link)
    except OSError as err:  # a symbolic link: to nothing (ENOENT) or in a loop (ELOOP)
        problem = "is a symbolic link to a missing target" if err.errno == errno.ENOENT else "is a symbolic link loop"
        where = "" if link == absolute else f"{_excerpt(str(link))!r} on its way "
        raise RunDirError(
            f"{shown}: {where}{problem} ({err.strerror}); remove the link or choose another {option}"
        ) from None


def _check_writable(out: Path, shown: str, option: str) -> None:
    """RunDirError unless the directory ``out``, or the nearest folder above it that exists, accepts a file."""
    existing = next(p for p in (out, *out.parents) if p.exists())
    if not existing.is_dir():
        raise RunDirError(f"{shown}: {str(existing)!r} is a file, not a directory; choose another {option}")
    try:
        handle, probe = tempfile.mkstemp(prefix=".jaxquad-probe.", suffix=".tmp", dir=existing)
        os.close(handle)
        os.unlink(probe)
    except OSError as err:
        raise RunDirError(
            f"{shown}: cannot write in {str(existing)!r} ({err.strerror}); choose another {option}"
        ) from None


def _marker(out: Path) -> dict | None:
    """The ``run.json`` of ``out``: None when there is none, ``{}`` when it cannot be read."""
    path = out / MARKER
    if not path.exists():
        return None
    try:
        marker = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        return {}
    return marker if isinstance(marker, dict) else {}


def _clear(out: Path) -> None:
    for entry in out.iterdir():
        if entry.is_dir() and not entry.is_symlink():
            shutil.rmtree(entry)
        else:
            entry.unlink()


def _start(out: Path, command: str, settings: dict) -> bool:
    io.write_json(
        out / MARKER, {"command": command, "jaxquad_version": __version__, "settings": settings, "complete": False}
    )
    return False


def _tracked(out: Path) -> bool:
    """Whether git tracks a file in ``out`` (the project's committed results); False outside a repository."""
    try:
        listed = subprocess.run(["git", "-C", str(out), "ls-files", "--", "."], capture_output=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return False
    return listed.returncode == 0 and bool(listed.stdout.strip())


def _holds(path: Path) -> bool:
    return path.is_file() or (path.is_dir() and any(path.iterdir()))


def _verdict(out: Path, option: str, command: str, settings, *, overwrite, resume, progress, again, partial) -> str:
    """What ``prepare`` does with ``out``, changing nothing: "start" (no earlier run), "clear" (the
    earlier run goes first) or "continue"; RunDirError where it refuses. ``settings`` None: not
    compared; ``partial``: only the keys that ``settings`` gives are compared."""
    shown = f"{option} = {_excerpt(str(out))!r}"
    _check_path(out, shown, option)
    if out.exists() and not out.is_dir():
        raise RunDirError(f"{shown}: is a file, not a directory; choose another {option}")
    _check_writable(out, shown, option)
    if not out.is_dir() or all(io.temporary(p) for p in out.iterdir()):  # another process's probe: empty
        return "start"
    if _tracked(out):
        raise RunDirError(f"{shown}: holds files that git tracks (committed results); pass --out to write elsewhere")
    marker = _marker(out)
    if marker is None:
        raise RunDirError(f"{shown}: holds files of no jaxquad run (no {MARKER}); choose another {option} or empty it")
    if marker and marker.get("command") != command:
        raise RunDirError(
            f"{shown}: holds a `jaxquad {marker.get('command')}` run, not a {command} one; choose another {option}"
        )
    if not marker and not overwrite:
        raise RunDirError(
            f"{shown}: its {MARKER} cannot be read; pass --overwrite to replace the run or choose another {option}"
        )
    if overwrite or (not marker.get("complete") and not any(_holds(out / name) for name in progress)):
        return "clear"
    if marker.get("jaxquad_version") != __version__:
        raise RunDirError(
            f"{shown}: holds a {command} run of jaxquad {marker.get('jaxquad_version')} (this is {__version__}); "
            f"pass --overwrite to replace it or choose another {option}"
        )
    if settings is not None:
        earlier = marker.get("settings", {})
        if partial:
            earlier = {k: v for k, v in earlier.items() if k in settings}
        if changed := differences(earlier, settings):
            raise RunDirError(
                f"{shown}: holds a {command} run of other settings ({changed}); pass --overwrite to replace it "
                f"or choose another {option}"
            )
    if not resume:
        raise RunDirError(
            f"{shown}: holds an earlier {command} run of the same settings; {again} or choose another {option}"
        )
    return "continue"


def check(
    out,
    option: str,
    command: str,
    settings: dict | None = None,
    *,
    overwrite: bool = False,
    resume: bool = False,
    progress: tuple = (),
    again: str = _AGAIN,
) -> None:
    """RunDirError where ``prepare`` would refuse ``out``, as far as ``settings`` tells; changes
    nothing. The command line's first look at its output directory, before JAX is imported:
    ``settings`` (None: not compared) may give only some of the run's settings, and only those
    are compared. The arguments are ``prepare``'s."""
    kw = {"overwrite": overwrite, "resume": resume, "progress": progress, "again": again}
    _verdict(Path(out), option, command, settings, partial=True, **kw)


def prepare(
    out,
    option: str,
    command: str,
    settings: dict,
    *,
    overwrite: bool = False,
    resume: bool = False,
    progress: tuple = (),
    again: str = _AGAIN,
) -> bool:
    """Make ``out`` ready for a run of ``command`` with ``settings`` (module docstring) and mark it;
    returns True when the run continues the earlier one there.

    ``option``: how the user gave ``out`` (``--out``), for the messages; ``resume``: continue an earlier
    run of the same settings; ``progress``: the entries of an unfinished run that hold results to
    continue from; ``again``: what to do about an earlier run of the same settings that is not resumed.
    """
    out = Path(out)
    kw = {"overwrite": overwrite, "resume": resume, "progress": progress, "again": again}
    verdict = _verdict(out, option, command, settings, partial=False, **kw)
    if verdict == "clear":
        _clear(out)
    if verdict != "continue":
        return _start(out, command, settings)
    io.remove_orphans(out)
    _mark(out, complete=False)
    return True


def _mark(out: Path, complete: bool) -> None:
    path = out / MARKER
    io.write_json(path, {**json.loads(path.read_text()), "complete": complete})


def finished(out) -> None:
    """Mark the run in ``out`` finished (its ``run.json``)."""
    _mark(Path(out), complete=True)
