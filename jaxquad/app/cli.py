"""Command line: ``jaxquad simulate``, ``jaxquad montecarlo``, ``jaxquad tune`` and ``jaxquad compare``.

``jaxquad simulate [--config FILE] [--set key=value ...] [--out DIR] [--x64]`` runs one scenario
(the built-in "paper" scenario by default), shows progress, prints a table of metrics and writes
DIR/summary.json, DIR/trajectory.npz and the figures; ``--gains FILE`` lays a gains file over the
scenario. ``jaxquad simulate --study DIR --sample K``
does the same for sample K of a Monte Carlo study (its scenario, seed and dtype from DIR/study.json).

``jaxquad montecarlo [--samples N] [--config FILE] [--set key=value ...] [--seed S] [--out DIR]
[--chunk-size C] [--x64] [--devices D]`` runs a Monte Carlo study (``jaxquad.app.study_dir``) and prints
its failure rate and metric statistics. ``--devices D`` splits the CPU into D XLA devices (it sets
``--xla_force_host_platform_device_count`` before JAX starts); the study is sharded over all devices.
``--coordinator HOST:PORT --num-processes P --process-id I`` joins a study run by P processes
(``jax.distributed``), e.g. one per host; process 0 prints the results and writes DIR.

``jaxquad tune [--config FILE] [--set key=value ...] [--out DIR] [--resume] [--x64] [--no-evaluate]``
tunes the gains named in the scenario's ``[tune.bounds]`` (``jaxquad.app.tune_study``), printing one line
per iteration, and writes DIR/gains.toml, which ``jaxquad simulate --gains DIR/gains.toml`` flies.

``jaxquad compare [--config FILE] [--controllers K ...] [--scenarios S ...] [--samples N] [--out DIR]
[--x64]`` flies several control laws on the same scenarios and uncertainty samples
(``jaxquad.app.comparison``; FILE holds a ``[compare]`` table) and writes DIR/comparison.md, comparison.json
and the figures.

``jaxquad worst-case [--config FILE] [--set key=value ...] [--budget SECONDS] [--method M] [--out DIR]
[--resume] [--x64]`` searches the time-varying uncertainty of ``[worst_case.bounds]`` that maximises
``worst_case.objective`` (``jaxquad.app.worst_case_study``) and writes DIR/summary.json and worst.toml,
which ``jaxquad simulate --config DIR/worst.toml --x64`` flies.

Every command checks its output directory before compiling and never mixes two runs there
(``jaxquad.app.run_dir``); ``--overwrite`` replaces the earlier run. A ``--config`` FILE may also name
a scenario of the library (``jaxquad/config/scenarios/``), e.g. ``loop``.
Each command is a module of ``jaxquad.app.commands``. Every command keeps its compiled programs in a
persistent compilation cache (``jaxquad.app.compile_cache``: ``~/.cache/jaxquad/jax`` by default,
``JAXQUAD_COMPILATION_CACHE=off`` turns it off), so that its second run does not compile them again.
"""

from __future__ import annotations

import argparse
import contextlib
import sys

from jaxquad.app import compile_cache, failures
from jaxquad.app.commands import compare, montecarlo, simulate, tune, worst_case
from jaxquad.sim import xla_flags

__all__ = ["build_parser", "main"]


class _Parser(argparse.ArgumentParser):
    """An argument parser whose refusal is one line, ``jaxquad COMMAND: error: ...``, exit code 2
    (argparse's own prints the usage above it); its subcommands' parsers are of this class too."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command; each sets ``handler(args) -> exit code``."""
    parser = _Parser(prog="jaxquad", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for command in (simulate, montecarlo, tune, compare, worst_case):
        command.add_parser(sub)
    return parser


def main(argv=None) -> int:
    """Run the command of ``argv`` (default ``sys.argv[1:]``, the program's); returns its exit code.
    An interrupt, a file that cannot be written and an exception no check foresaw end in one line
    (``jaxquad.app.failures``), never a traceback."""
    args = build_parser().parse_args(argv)
    args.argv = list(sys.argv[1:] if argv is None else argv)  # the command as typed, for "resume with: ..."
    if argv is None:  # run as a program: Ctrl-C stops it at once, even inside a compiled computation
        failures.stop_at_once_on_interrupt(args.command)
    # Before the first computation: XLA reads its flags once, JAX its cache settings on import. main()
    # called in a process whose JAX runs already keeps that process's flags and cache.
    compile_cache.configure()
    with contextlib.suppress(xla_flags.BackendStartedError):
        xla_flags.configure()
    try:
        return args.handler(args)
    except KeyboardInterrupt:
        return failures.interrupted(args.command)
    except failures.WriteError as err:  # a full disk, a file system made read-only: what is written stays complete
        return failures.cannot_write(args.command, err)
    except Exception as err:  # the one handler of failures that no check foresaw
        return failures.internal_error(args.command, err)
    finally:
        failures.note("")


if __name__ == "__main__":
    sys.exit(main())
