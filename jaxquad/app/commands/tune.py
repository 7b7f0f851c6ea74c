"""``jaxquad tune``: a gain-tuning study of a scenario (``jaxquad.app.tune_study``)."""

from __future__ import annotations

import math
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

__all__ = ["add_parser", "tune"]


def add_parser(sub) -> None:
    what = (
        "tune gains: minimise a loss over samples of the scenario's uncertainty with the optimiser of "
        "tune.method (CMA-ES, a gradient method or random search)"
    )
    tn = sub.add_parser("tune", help=what, description=what)
    tn.add_argument("--config", type=path, action="append", default=None, help=CONFIG_HELP + "; with [tune] sections")
    add_set(tn, "--set tune.iterations=20 --set 'tune.bounds.mu1=[1, 50]'")
    tn.add_argument("--out", type=path, default=None, help="output directory (default: tune.dir)")
    again = tn.add_mutually_exclusive_group()  # one of the two: continue the earlier run or replace it
    again.add_argument("--resume", action="store_true", help="continue from the checkpoint in the output directory")
    add_overwrite(again)
    tn.add_argument("--x64", action="store_true", help="simulate in float64 (default float32)")
    tn.add_argument(
        "--no-evaluate", action="store_true", help="skip the final before/after validation studies and figures"
    )
    tn.set_defaults(handler=tune)


def _tune_printer(iterations: int, line):
    """A ``progress(record)`` callback of ``tune.tune`` on the ``progress.Line`` ``line``, each value
    named: the iteration, its loss, the gradient norm (a population's best loss so far), the run's
    seconds and, from the second iteration after the first of this run (which also compiles), the
    ETA; each validation and each warning (``app.tune_warnings``) when it first holds, as a line
    that stays."""
    from jaxquad.app import tune_warnings

    first: dict = {}
    history: list = []
    warned: set = set()

    def report(record):
        first.setdefault("start", (record["iteration"] - 1, record["seconds"]))
        done, seconds = record["iteration"] - first["start"][0], record["seconds"] - first["start"][1]
        # The first iteration of a run also compiles; later ones give the rate.
        left = iterations - record["iteration"]
        eta = f"  ETA={seconds / (done - 1) * left:.0f} s" if done > 1 and left > 0 else ""
        # A gradient step shows the gradient's norm, a population's generation the best cost so far.
        shown = f"|grad|={record['grad_norm']:.3g}" if "grad_norm" in record else f"best={record['best_so_far']:.5g}"
        line.show(
            f"  iteration={record['iteration']}/{iterations}  loss={record['loss']:.5g}  {shown}  "
            f"elapsed={record['seconds']:.1f} s{eta}"
        )
        if "validation" in record:
            val = record["validation"]
            if math.isnan(val["pos_rms"]):  # every sample diverged: no mean to show
                errors = f"diverged at t = {val['diverge_time']:.3f} s (the first of all {val['diverged']} samples)"
            else:
                errors = (
                    f"position RMS: run={val['pos_rms']:.4g} m, final window={val['pos_rms_window']:.4g} m  "
                    f"peak rate={val['rate_peak']:.3g} rad/s  diverged={val['diverged']}"
                )
            line.note(f"    validation at iteration {record['iteration']}: loss={val['loss']:.5g}  {errors}")
        history.append(record)
        for text in tune_warnings.warnings(history):
            if text not in warned:
                warned.add(text)
                line.note(f"    warning: {text}")

    return report


def _report_table(report: dict) -> str:
    """The before/after validation table of ``jaxquad tune``'s report, each metric with its unit
    (``metrics.units``; "-": none)."""
    from jaxquad.app import io
    from jaxquad.sim import metrics as metrics_lib

    rows = report["validation"]
    names = list(rows)
    metrics = [m for m in rows[names[0]] if m != "samples"]
    units = metrics_lib.units()
    lines = ["  " + "metric".ljust(20) + "".join(n.rjust(16) for n in names) + "tuned/default".rjust(15) + "  unit"]
    for metric in metrics:
        ratio = report["ratios_flown"].get(metric)
        lines.append(
            "  "
            + metric.ljust(20)
            + "".join(io.number(rows[n][metric], ".5g").rjust(16) for n in names)
            + (io.number(ratio, ".3f").rjust(15) if ratio is not None else "".rjust(15))
            + f"  {units[metric]}"
        )
    return "\n".join(lines)


def _minimax_table(summary: dict) -> str:
    """The worst case of fresh searches and the validation Monte Carlo, default against tuned gains."""
    from jaxquad.app import io

    rows = [
        ("worst case (median of seeds)", "worst", summary["objective"] + " [m]"),
        ("validation cost (median)", "mc_median", "tuning objective [-]"),
        ("validation position RMS (median)", "mc_pos_rms_median", "m"),
        ("validation diverged", "diverged", f"of {summary['default']['samples']}"),
    ]
    lines = [
        "  " + "minimax".ljust(34) + "default".rjust(12) + "tuned".rjust(12) + "tuned/default".rjust(15) + "  unit"
    ]
    for name, key, unit in rows:
        default, tuned = summary["default"][key], summary["tuned"][key]
        ratio = io.number(tuned / default, ".3f") if default else ""
        lines.append(
            "  "
            + name.ljust(34)
            + io.number(default, ".5g").rjust(12)
            + io.number(tuned, ".5g").rjust(12)
            + ratio.rjust(15)
            + f"  {unit}"
        )
    return "\n".join(lines)


_AGAIN = "pass --resume to continue it or --overwrite to start again"


def tune(args) -> int:
    """Run ``jaxquad tune`` (``jaxquad.app.cli``); returns the exit code."""
    from jaxquad.app import run_dir
    from jaxquad.config import files, identity
    from jaxquad.config.keys import ScenarioError

    checks = {"overwrite": args.overwrite, "resume": args.resume, "progress": run_dir.PROGRESS["tune"], "again": _AGAIN}
    try:  # before JAX: the directory and the settings as given
        given = files.merged(args.config, args.set)
        if (out := args.out or files.output_dir(given, "tune")) is not None:
            run_dir.check(out, "--out", "tune", identity.settings(given, dtype=dtype_name(args.x64)), **checks)
        from jaxquad.config import scenario as scenario_lib
        from jaxquad.config import validate as validation

        scenario = validation.validate(given)  # the files read once
    except (ScenarioError, run_dir.RunDirError) as err:
        return error("tune", err)

    import jax

    jax.config.update("jax_enable_x64", bool(args.x64))
    import jax.numpy as jnp

    from jaxquad.app import tune_study
    from jaxquad.app.progress import Line
    from jaxquad.studies import tuning as tune

    dtype = jnp.float64 if args.x64 else jnp.float32
    out_dir = Path(args.out or scenario.tune.dir)
    try:
        resume_from = out_dir if args.resume else None
        plan = tune_study.check(scenario, dtype, evaluate=not args.no_evaluate, resume_from=resume_from)
        continuing = run_dir.prepare(out_dir, "--out", "tune", plan.identity, **checks)
    except (scenario_lib.ScenarioError, tune.TuneError, run_dir.RunDirError) as err:
        return error("tune", err)
    iterations = plan.settings.iterations
    announce_resumable(
        f"jaxquad tune: scenario {scenario.name!r}, {jnp.dtype(dtype).name}, into {out_dir}", args, continuing
    )
    tic = time.perf_counter()
    line = Line()
    try:
        searching = None
        if plan.search is not None:
            budget, printer = plan.search.budget, search_printer(line)
            searching = lambda label, method, state: printer(f"{label}: {method}", state, budget)
        report = tune_study.run(
            plan,
            out_dir,
            resume=args.resume,
            progress=_tune_printer(iterations, line),
            evaluate=not args.no_evaluate,
            searching=searching,
        )
    except (scenario_lib.ScenarioError, tune.TuneError) as err:
        return error("tune", err)
    finally:
        line.end()
    run_dir.finished(out_dir)
    if "validation" in report:
        print(_report_table(report))
    if "minimax" in report:
        print(_minimax_table(report["minimax"]))
    for text in report["warnings"]:
        print(f"  warning: {text}", file=sys.stderr)
    print(
        f"  done in {time.perf_counter() - tic:.1f} s; best validated iteration {report['best_iteration']}; wrote "
        f"{out_dir}/gains.toml, history.json, report.json"
        + (", summary.json" if "minimax" in report else "")
        + (", " + ", ".join(report["figures"]) if "figures" in report else ""),
        file=sys.stderr,
    )
    return 0
