"""The command line's persistent compilation cache: a second run of a command loads its programs
from disk instead of compiling them.

Every command turns it on before JAX is imported (``configure``, called by ``jaxquad.app.cli.main``),
through the environment that JAX reads when it is imported:

* ``JAXQUAD_COMPILATION_CACHE`` unset or empty: the directory ``JAX_COMPILATION_CACHE_DIR`` where
  that is set (JAX's own setting wins), else ``DEFAULT`` (``$XDG_CACHE_HOME/jaxquad/jax``,
  ``~/.cache/jaxquad/jax`` without ``XDG_CACHE_HOME``);
* ``JAXQUAD_COMPILATION_CACHE=off``: no persistent cache, not even JAX's own;
* ``JAXQUAD_COMPILATION_CACHE=DIR``: the directory DIR.

An environment variable rather than a scenario key or an option: the cache changes no result (a
program loaded is the executable that compiling it gave, and its key holds the program, the XLA
flags, the devices and the versions of JAX and XLA), so it belongs to the machine, not to a run's
settings, and it must be set before JAX is imported, before any scenario is read.

Every program is kept (``MIN_COMPILE_SECONDS``): the many small ones of a scenario's set-up add up
(docs/performance.md). JAX keeps no program with a host callback (``jax.debug.callback``), which is why
``jaxquad simulate`` reports its progress from Python between chunks (``sim.time_loop.chunked``).
The directory is not bounded (JAX bounds it by ``JAX_COMPILATION_CACHE_MAX_SIZE`` only with the
``filelock`` package installed); removing it loses nothing but the compilations.

A process whose JAX is imported already (a notebook or a test calling ``cli.main``) keeps its own
settings, as it keeps its XLA flags (``sim.xla_flags``).
"""

from __future__ import annotations

import os
import sys
from collections.abc import MutableMapping
from pathlib import Path

__all__ = ["DEFAULT", "ENV", "MIN_COMPILE_SECONDS", "configure", "directory"]

ENV = "JAXQUAD_COMPILATION_CACHE"
OFF = "off"
DEFAULT = Path("jaxquad") / "jax"  # under $XDG_CACHE_HOME, or ~/.cache
MIN_COMPILE_SECONDS = 0.0  # [s] programs that compiled in less are not kept (JAX's default: 1 s)


def directory(environ: MutableMapping[str, str] = os.environ) -> Path | None:
    """The cache directory the environment ``environ`` names (module docstring); None: off."""
    given = environ.get(ENV, "")
    if given == OFF:
        return None
    if given:
        return Path(given).expanduser().absolute()
    if environ.get("JAX_COMPILATION_CACHE_DIR"):
        return Path(environ["JAX_COMPILATION_CACHE_DIR"])
    return Path(environ.get("XDG_CACHE_HOME") or Path.home() / ".cache").expanduser() / DEFAULT


def configure(environ: MutableMapping[str, str] = os.environ) -> Path | None:
    """Turn the persistent compilation cache on (or off) in ``environ`` for JAX to read when it is
    imported; the directory (None: off, or JAX imported already, or the directory cannot be made).
    A ``JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS`` that the user gave is kept."""
    if "jax" in sys.modules:
        return None
    folder = directory(environ)
    if folder is not None:
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError:  # a read-only home: the commands run as without the cache
            folder = None
    if folder is None:
        environ["JAX_ENABLE_COMPILATION_CACHE"] = "false"
        return None
    environ["JAX_COMPILATION_CACHE_DIR"] = str(folder)
    environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", str(MIN_COMPILE_SECONDS))
    return folder
