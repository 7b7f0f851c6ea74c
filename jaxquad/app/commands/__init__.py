"""The commands of ``jaxquad`` (``jaxquad.app.cli``): one module per command, each with ``add_parser``
(its arguments) and its handler. A handler checks its output directory (``run_dir.check``, on the
scenario as given) before it imports anything of JAX, which takes seconds, and imports JAX only
after the input is checked."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from jaxquad.app import failures

__all__ = [
    "CONFIG_HELP",
    "add_overwrite",
    "add_set",
    "announce_resumable",
    "dtype_name",
    "error",
    "path",
    "search_printer",
]

CONFIG_HELP = "scenario TOML file laid over the built-in 'paper' scenario (repeatable: later files over earlier ones)"


def error(command: str, err) -> int:
    """Print ``jaxquad COMMAND: error: ERR`` on stderr; returns the exit code 2."""
    print(f"jaxquad {command}: error: {err}", file=sys.stderr)
    return 2


def path(text: str) -> Path:
    """The ``type`` of an option that names a file or directory: the path ``text``; an empty one
    is refused (``Path("")`` would be the current directory, which the user did not name)."""
    if not text:
        raise argparse.ArgumentTypeError("expected a path, not an empty string")
    return Path(text)


def add_set(parser, example: str) -> None:
    """The repeatable ``--set KEY=VALUE`` option of the scenario commands."""
    parser.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help=f"override one key, e.g. {example} (repeatable)"
    )


def add_overwrite(parser) -> None:
    """The ``--overwrite`` option: replace the earlier run in the output directory (``jaxquad.app.run_dir``)."""
    parser.add_argument(
        "--overwrite", action="store_true", help="delete the earlier run in the output directory first, then run"
    )


def dtype_name(x64: bool) -> str:
    """The float dtype of a run, by name: float64 with ``--x64``, else float32."""
    return "float64" if x64 else "float32"


def announce_resumable(head: str, args, continuing: bool) -> None:
    """Start a command that checkpoints and resumes (``tune``, ``worst-case``): print its ``head`` line, with
    what ``--resume`` found, and the compiling line on stderr, and have an interrupt print the command
    that resumes it (``failures.note``); ``args.argv`` is the command line as given."""
    found = (" (resuming)" if continuing else " (nothing to resume: starting)") if args.resume else ""
    print(head + found, file=sys.stderr)
    print("  compiling (the first iteration includes it) ...", file=sys.stderr)
    resumed = args.argv + ([] if args.resume else ["--resume"])
    failures.note(f"(it continues from its last checkpoint); resume with: jaxquad {shlex.join(resumed)}")


def search_printer(line):
    """A ``progress(search, state, budget)`` callback of a worst-case search on the ``progress.Line``
    ``line`` (``worst_case_study.run``'s, whose ``search`` is the method; minimax tuning's, which
    names the search too): the search, the iteration, the best cost so far, the seconds and the ETA
    against the ``worst_case.Budget`` (of seconds: what is left of it; of iterations: at the rate since
    the search's first iteration of this run, which also compiles); each search's last line stays."""
    first: dict = {}

    def report(search: str, state, budget) -> None:
        start = first.setdefault(search, (state.iteration - 1, state.seconds))
        done, seconds = state.iteration - start[0], state.seconds - start[1]
        left = []
        if budget.seconds is not None:
            left.append(budget.seconds - state.seconds)
        if budget.iterations is not None and done > 1:
            left.append(seconds / (done - 1) * (budget.iterations - state.iteration))
        eta = f"  ETA={max(min(left), 0.0):.0f} s" if left else ""
        of = f"/{budget.iterations}" if budget.iterations is not None else ""
        best = f"{state.cost:.5g}" + (" (diverged)" if state.diverged else "")
        text = f"  {search}  iteration={state.iteration}{of}  best={best}  elapsed={state.seconds:.1f} s{eta}"
        line.show(text, last=budget.spent(state.seconds, state.iteration))

    return report
