"""Regenerate the committed results in ``tuning/results/``, each directory by the command that makes it.

A command never writes into committed results (``jaxquad.app.run_dir`` refuses a directory that git
tracks files in), and every study file's default output lies under ``runs/``. This script runs each
study's command (``STUDIES``) into ``runs/regenerate/NAME`` and, once it has finished, replaces
``tuning/results/NAME`` with what it wrote, less the files that ``.gitignore`` leaves out
(checkpoints, validation and comparison studies). The studies run in the order listed: the
``baselines/compare`` rows fly the gains that the tuning studies before it wrote. Rerun after an
interruption, a study continues where it stopped (``jaxquad tune --resume``; ``jaxquad compare``
resumes its rows' studies).

Each directory is rebuilt from the study files and defaults as they are now. A result made before
they last changed comes out different, and the numbers that README.md and docs/ quote from it are
to be updated with it: ``robust``, ``crazyflie``, ``lee434`` and the baselines were tuned by
gradient descent (Adam), ``robust`` and the baselines on the final-window objective, and
``compare`` predates multi-output fusion. All of it takes about 3 hours on 2 cores (the times
quoted in docs/tuning.md, docs/control-laws.md and docs/vehicles.md).

    python tuning/regenerate.py                    # every study, in order
    python tuning/regenerate.py paper robust       # those studies (names as in tuning/results/)
    python tuning/regenerate.py --list             # print each study's command, run nothing
"""

from __future__ import annotations

import argparse
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = Path("tuning/results")  # the committed results, relative to ROOT
STAGING = Path("runs/regenerate")  # where each command writes, relative to ROOT

_JAXQUAD = [sys.executable, "-m", "jaxquad.app.cli"]
_PAPER = ["--config", "tuning/paper/tune.toml"]
_BASELINE = [*_PAPER, "--config", "tuning/baselines/tune.toml", "--set"]
_CRAZYFLIE = ["--config", "crazyflie", "--config", "tuning/crazyflie/tune.toml"]
_COMPARE_OPTIMIZERS = [sys.executable, "tuning/compare_optimizers.py"]
_VALIDATION_64 = ["--set", "tune.validation.samples=64"]

# tuning/results/NAME -> the command that makes it, less its output option (added by ``command``).
STUDIES = {
    "paper": [*_JAXQUAD, "tune", *_PAPER],
    "robust": [*_JAXQUAD, "tune", *_PAPER, "--config", "tuning/robust/tune.toml"],
    "minimax": [*_JAXQUAD, "tune", *_PAPER, "--config", "tuning/minimax/tune.toml"],
    "crazyflie": [*_JAXQUAD, "tune", *_CRAZYFLIE],
    "crazyflie-single-rate": [*_JAXQUAD, "tune", *_CRAZYFLIE, "--config", "tuning/crazyflie/single-rate.toml"],
    "crazyflie-position-10hz": [*_JAXQUAD, "tune", *_CRAZYFLIE, "--config", "tuning/crazyflie/position-10hz.toml"],
    "crazyflie-rates": [sys.executable, "tuning/crazyflie/rates.py"],
    "lee434": [*_JAXQUAD, "tune", "--config", "lee434", "--config", "tuning/lee434/tune.toml"],
    "baselines/euler_fts": [*_JAXQUAD, "tune", *_BASELINE, "controller.kind=euler_fts", "--no-evaluate"],
    "baselines/se3": [*_JAXQUAD, "tune", *_BASELINE, "controller.kind=se3", "--no-evaluate"],
    # validated every 5 iterations, so that the best iterate is found before the divergences
    "baselines/pid": [*_JAXQUAD, "tune", *_BASELINE, "controller.kind=pid", "--no-evaluate"]
    + ["--set", "tune.validate_every=5"],
    "baselines/compare": [*_JAXQUAD, "compare", "--config", "tuning/baselines/compare.toml"],
    "baselines/stress": [*_JAXQUAD, "compare", "--config", "tuning/baselines/stress.toml"],
    "compare": [*_COMPARE_OPTIMIZERS, "--seeds", "3", "--budget", "120", *_VALIDATION_64],
    "compare-paper-rerun": [*_COMPARE_OPTIMIZERS, "--seeds", "1", *_PAPER, *_VALIDATION_64],
}


def command(name: str) -> list:
    """The command that writes study ``name`` into its staging directory (continuing an earlier start)."""
    resume = ["--resume"] if STUDIES[name][len(_JAXQUAD) : len(_JAXQUAD) + 1] == ["tune"] else []
    return [*STUDIES[name], "--out", str(STAGING / name), *resume]


def _ignored(paths: list) -> set:
    """Those of ``paths`` (relative to ROOT) that ``.gitignore`` leaves out."""
    listed = subprocess.run(
        ["git", "check-ignore", "--stdin"], cwd=ROOT, input="\n".join(map(str, paths)), capture_output=True, text=True
    )
    return {Path(line) for line in listed.stdout.splitlines()}


def publish(name: str) -> list:
    """Replace ``tuning/results/NAME`` with the staged run's files that git keeps; returns them."""
    staged, target = ROOT / STAGING / name, RESULTS / name
    files = [target / p.relative_to(staged) for p in sorted(staged.rglob("*")) if p.is_file()]
    kept = [path for path in files if path not in _ignored(files)]
    shutil.rmtree(ROOT / target, ignore_errors=True)
    for path in kept:
        (ROOT / path).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(staged / path.relative_to(target), ROOT / path)
    return kept


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "names", nargs="*", metavar="NAME", help=f"studies to regenerate (default all: {', '.join(STUDIES)})"
    )
    parser.add_argument("--list", action="store_true", help="print each study's command and run nothing")
    args = parser.parse_args(argv)
    if unknown := [n for n in args.names if n not in STUDIES]:
        parser.error(f"NAME = {unknown[0]!r}: expected one of {', '.join(STUDIES)}")
    for name in [n for n in STUDIES if n in args.names] if args.names else list(STUDIES):
        shown = shlex.join(["python" if word == sys.executable else word for word in command(name)])
        print(f"{RESULTS / name}: {shown}", file=sys.stderr, flush=True)
        if args.list:
            continue
        if (done := subprocess.run(command(name), cwd=ROOT)).returncode != 0:
            print(f"{RESULTS / name}: failed (exit status {done.returncode}); left as it was", file=sys.stderr)
            return done.returncode
        print(f"{RESULTS / name}: {len(publish(name))} files written", file=sys.stderr, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
