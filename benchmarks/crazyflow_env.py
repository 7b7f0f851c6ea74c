"""crazyflow's own virtual environment, ``benchmarks/.venv-crazyflow``: crazyflow pins another jax than
jaxquad, so its scripts (``crazyflow_peer.py``, ``crazyflow_dynamics.py``) run there, in a subprocess.
Made from the package registry on first use (about 40 s); standard library only."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

__all__ = ["REQUIREMENT", "VENV", "python"]

REQUIREMENT = "crazyflow==0.4.0"
VENV = Path(__file__).resolve().parent / ".venv-crazyflow"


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
