"""crazyflow's own virtual environment: crazyflow pins another jax than jaxquad, so its scripts
(``crazyflow_peer.py``, ``crazyflow_dynamics.py``) run there, in a subprocess. Made from the package
registry on first use (40–80 s) in the user's cache, ``$XDG_CACHE_HOME/jaxquad/venv-crazyflow-0.4.0``
(``~/.cache`` without it; ``JAXQUAD_CRAZYFLOW_VENV`` names another folder), so that every clone and
every CI run on a machine shares one; standard library only."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

__all__ = ["REQUIREMENT", "VENV", "python"]

REQUIREMENT = "crazyflow==0.4.0"
_CACHE = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
VENV = Path(os.environ.get("JAXQUAD_CRAZYFLOW_VENV") or _CACHE / "jaxquad" / "venv-crazyflow-0.4.0")


def python(log=lambda line: print(line, file=sys.stderr)) -> Path:
    """The Python of crazyflow's virtual environment, made anew with ``REQUIREMENT`` installed unless an
    earlier call completed that install (its requirement is then in ``requirement.txt`` there).
    ``log`` gets a line when it makes one; ``subprocess.CalledProcessError`` where it cannot."""
    interpreter = VENV / "bin" / "python"
    done = VENV / "requirement.txt"
    if not done.exists() or done.read_text() != REQUIREMENT:
        log(f"[crazyflow] making {VENV} with {REQUIREMENT} ...")
        subprocess.run([sys.executable, "-m", "venv", "--clear", str(VENV)], check=True, capture_output=True)
        subprocess.run(
            [str(interpreter), "-m", "pip", "install", "--quiet", REQUIREMENT], check=True, capture_output=True
        )
        done.write_text(REQUIREMENT)
    return interpreter
