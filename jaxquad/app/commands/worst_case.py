"""``jaxquad worst-case``: the time-varying uncertainty inside a box that maximises a metric of the loop
(``jaxquad.app.worst_case_study``)."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from jaxquad.app.commands import (
    CONFIG_HELP,
    add_overwrite,
    add_set,
    announce_resumable,
    dtype_name,
    error,
    path,
    search_printer,
)

__all__ = ["add_parser", "worst_case"]

COMMAND = "worst-case"


def add_parser(sub) -> None:
    what = (
        "search the knot signals of mass, inertia, force and torque inside [worst_case.bounds] that maximise "
        "worst_case.objective, confirm the worst in float64 and rank it against Monte Carlo"
    )
    wc = sub.add_parser(COMMAND, help=what, description=what)
    wc.add_argument("--config", type=path, action="append", default=None, help=CONFIG_HELP + "; with [worst_case]")
    add_set(wc, "--set worst_case.knots=16 --set worst_case.bounds.torque=0.5")
    wc.add_argument(
        "--budget", type=float, default=None, metavar="SECONDS", help="wall clock of the search (worst_case.budget)"
    )
    wc.add_argument("--method", default=None, help="search method (worst_case.method)")
    wc.add_argument("--out", type=path, default=None, help="output directory (default: worst_case.dir)")
    again = wc.add_mutually_exclusive_group()  # one of the two: continue the earlier run or replace it
    again.add_argument("--resume", action="store_true", help="continue from the checkpoint in the output directory")
    add_overwrite(again)
    wc.add_argument("--x64", action="store_true", help="search in float64 (default float32; confirmed in float64)")
    wc.set_defaults(handler=worst_case)


_OPTIONS = {"budget": "--budget", "method": "--method"}  # the [worst_case] keys they set


def _given(args) -> dict:
    """``{"worst_case.KEY": value}`` that ``--budget`` and ``--method`` set, where given."""
    return {f"worst_case.{key}": value for key in _OPTIONS if (value := getattr(args, key)) is not None}


def _toml(value) -> str:
    """An option's value in TOML syntax, a whole number of seconds as the user would type it (``-1``)."""
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a TOML basic string
    return str(int(value)) if value.is_integer() and abs(value) < 1e15 else repr(value)


def _table(summary: dict) -> str:
    """The worst case's costs and its rank against each Monte Carlo stream."""
    from jaxquad.app import io

    cost = lambda value: io.number(value, ".5g")
    lines = [
        f"  {summary['objective']}: worst {cost(summary['worst_cost'])} ({summary['method']}, {summary['dtype']}), "
        f"{cost(summary['worst_cost_float64'])} in float64 at the own step (ratio "
        f"{io.number(summary['confirmed_ratio'], '.6f')}){'; diverged' if summary['diverged_float64'] else ''}",
        f"  {'Monte Carlo'.ljust(12)}  {'above':>11}  {'max':>10}  {'median':>10}  {'p99.9':>10}  diverged",
    ]
    for kind, rank in summary["rank"].items():
        above = f"{rank['above']}/{rank['samples']}"
        cells = "  ".join(cost(rank[k]).rjust(10) for k in ("max", "median", "p999"))
        lines.append(f"  {kind.ljust(12)}  {above:>11}  {cells}  {rank['diverged']}")
    return "\n".join(lines)


_AGAIN = "pass --resume to continue it or --overwrite to start again"


def worst_case(args) -> int:
    """Run ``jaxquad worst-case`` (``jaxquad.app.cli``); returns the exit code."""
    from jaxquad.app import run_dir
    from jaxquad.config import files, identity
    from jaxquad.config.keys import ScenarioError

    checks = {
        "overwrite": args.overwrite,
        "resume": args.resume,
        "progress": run_dir.PROGRESS[COMMAND],
        "again": _AGAIN,
    }
    overrides = list(args.set) + [f"{key}={_toml(value)}" for key, value in _given(args).items()]
    try:  # the directory and the settings as given, then the whole scenario and search: before anything compiles
        given = files.merged(args.config, overrides)
        if (out := args.out or files.output_dir(given, "worst_case")) is not None:
            settings = identity.settings(given, dtype=dtype_name(args.x64))
            run_dir.check(out, "--out", COMMAND, settings, **checks)
        from jaxquad.config import validate as validation
        from jaxquad.config import worst_case_plan

        scenario = validation.validate(given, {key: _OPTIONS[key.partition(".")[2]] for key in _given(args)})
        worst_case_plan.check(scenario)
    except (ScenarioError, run_dir.RunDirError) as err:
        return error(COMMAND, err)

    import jax

    jax.config.update("jax_enable_x64", bool(args.x64))
    from jaxquad.app import worst_case_study
    from jaxquad.app.progress import Line

    out_dir = Path(args.out or scenario.worst_case.dir)
    try:
        plan = worst_case_plan.plan(scenario, dtype_name(args.x64))
        continuing = run_dir.prepare(out_dir, "--out", COMMAND, plan.identity, **checks)
        state = worst_case_study.resumed(plan, out_dir) if continuing else None
    except (ScenarioError, run_dir.RunDirError) as err:  # ScenarioError: a WorstCaseError too
        return error(COMMAND, err)
    box = plan.problem.box
    head = (
        f"jaxquad {COMMAND}: scenario {scenario.name!r}, {plan.dtype}, {plan.settings.method} over "
        f"{', '.join(box.channels)} ({box.dims} knots), {box.horizon:g} s at dt = {plan.search.integration.dt:g} s, "
        f"into {out_dir}"
    )
    announce_resumable(head, args, continuing)
    tic = time.perf_counter()
    line = Line()
    try:
        summary = worst_case_study.run(plan, out_dir, state, progress=search_printer(line))
    finally:
        line.end()
    run_dir.finished(out_dir)
    print(_table(summary))
    print(
        f"  done in {time.perf_counter() - tic:.1f} s; wrote {out_dir}/summary.json, worst.toml, trajectory.npz, "
        + ", ".join(summary["figures"]),
        file=sys.stderr,
    )
    return 0
