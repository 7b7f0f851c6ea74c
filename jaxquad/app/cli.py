"""Command line: ``jaxquad simulate``, ``jaxquad montecarlo``, ``jaxquad tune`` and ``jaxquad compare``.

``jaxquad simulate [--config FILE] [--set key=value ...] [--out DIR] [--x64]`` runs one scenario
(the built-in "paper" scenario by default), shows progress, prints a table of metrics and writes
DIR/summary.json, DIR/trajectory.npz and the figures; ``--gains FILE`` lays a gains file over the
scenario. ``jaxquad simulate --study DIR --sample K``
does the same for sample K of a Monte Carlo study (its scenario, seed and dtype from DIR/study.json).

``jaxquad montecarlo [--samples N] [--config FILE] [--set key=value ...] [--seed S] [--out DIR]
[--chunk-size C] [--x64] [--devices D]`` runs a Monte Carlo study (``jaxquad.studies.montecarlo``) and prints
its failure rate and metric statistics. ``--devices D`` splits the CPU into D XLA devices (it sets
``--xla_force_host_platform_device_count`` before JAX starts); the study is sharded over all devices.

``jaxquad tune [--config FILE] [--set key=value ...] [--out DIR] [--resume] [--x64] [--no-evaluate]``
tunes the gains named in the scenario's ``[tune.bounds]`` (``jaxquad.app.tune_study``), printing one line
per iteration, and writes DIR/gains.toml, which ``jaxquad simulate --gains DIR/gains.toml`` flies.

``jaxquad compare [--config FILE] [--controllers K ...] [--scenarios S ...] [--samples N] [--out DIR]
[--x64]`` flies several control laws on the same scenarios and uncertainty samples
(``jaxquad.studies.compare``; FILE holds a ``[compare]`` table) and writes DIR/comparison.md, comparison.json
and the figures.

A ``--config`` FILE may also name a scenario of the library (``jaxquad/config/scenarios/``), e.g. ``loop``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

__all__ = ["main"]

CONFIG_HELP = "scenario TOML file laid over the built-in 'paper' scenario (repeatable: later files over earlier ones)"


def _progress_printer(total_steps: int, step_seconds: float, stream=sys.stderr):
    """A ``progress(step)`` callback printing percent, simulated time, elapsed time and ETA; its
    clock starts at the first call (step 0), after compilation."""
    start = None

    def report(step):
        nonlocal start
        step = int(step)
        start = time.perf_counter() if start is None else start
        elapsed = time.perf_counter() - start
        fraction = step / total_steps
        eta = elapsed * (1.0 - fraction) / fraction if fraction > 0 else float("nan")
        stream.write(
            f"\r  simulating {100 * fraction:5.1f} %  t = {step * step_seconds:7.2f} s   "
            f"elapsed {elapsed:6.1f} s   ETA {eta:6.1f} s "
        )
        stream.flush()

    return report


def _metrics_table(metrics: dict) -> str:
    def fmt(value):
        if isinstance(value, list):
            return "(" + ", ".join(fmt(v) for v in value) + ")"
        if isinstance(value, bool) or value is None:
            return str(value)
        return f"{value:.4g}"

    width = max(len(k) for k in metrics)
    return "\n".join(f"  {k.ljust(width)}  {fmt(v)}" for k, v in metrics.items())


def _error(command: str, err: Exception) -> int:
    print(f"jaxquad {command}: error: {err}", file=sys.stderr)
    return 2


def _scenario_and_precision(args):
    """(doc, x64, study) of ``jaxquad simulate``: from --config/--set, or from --study/--sample."""
    from jaxquad.config import scenario as scenario_lib
    from jaxquad.studies import montecarlo

    if args.study is None:
        if args.sample is not None:
            raise scenario_lib.ScenarioError(f"--sample = {args.sample}: expected --study DIR with it")
        return scenario_lib.load(args.config, args.set, args.gains), bool(args.x64), None
    if args.config is not None or args.set or args.gains is not None:
        raise scenario_lib.ScenarioError(
            "--study: expected no --config, --gains or --set with it (the study fixes the scenario)"
        )
    study = montecarlo.read_study(args.study)
    if args.sample is None or not 0 <= args.sample < study["samples"]:
        raise scenario_lib.ScenarioError(
            f"--sample = {args.sample}: expected an integer in [0, {study['samples']}) (the study's samples)"
        )
    return study["config"], study["dtype"] == "float64", study


def simulate(args) -> int:
    """Run ``jaxquad simulate`` (module docstring); returns the exit code."""
    from jaxquad.config import scenario as scenario_lib
    from jaxquad.studies import montecarlo

    try:
        doc, x64, study = _scenario_and_precision(args)
    except (scenario_lib.ScenarioError, montecarlo.StudyError) as err:
        return _error("simulate", err)

    import jax

    jax.config.update("jax_enable_x64", x64)
    import jax.numpy as jnp

    from jaxquad.app import io, plotting
    from jaxquad.sim import metrics as metrics_lib
    from jaxquad.sim.rollout import rollout

    dtype = jnp.float64 if x64 else jnp.float32
    setup = scenario_lib.build(doc, dtype)
    name = doc.get("name", "paper")
    if study is not None:
        setup = montecarlo.sample_setup(study, setup, args.sample)
        name = f"{name}, sample {args.sample}"
    default_dir = (
        Path(args.study) / f"sample_{args.sample}" if study else doc.get("output", {}).get("dir", "runs/paper")
    )
    out_dir = Path(args.out or default_dir)
    config = setup.config
    print(
        f"jaxquad simulate: scenario {name!r}, {config.duration:g} s, "
        f"{config.n_steps} steps of {config.step:g} s ({config.integrator}, {config.mode}), "
        f"{jnp.dtype(dtype).name}",
        file=sys.stderr,
    )

    progress = _progress_printer(config.n_steps, config.step)
    run = jax.jit(lambda g, p, r, x: rollout(setup.controller, config, g, p, r, x, progress=progress))
    arguments = (setup.gains, setup.plant, setup.reference, setup.x0)
    print("  compiling ...", file=sys.stderr)
    tic = time.perf_counter()
    compiled = run.lower(*arguments).compile()
    compile_seconds = time.perf_counter() - tic
    tic = time.perf_counter()
    result = jax.block_until_ready(compiled(*arguments))
    run_seconds = time.perf_counter() - tic
    progress(config.n_steps)
    print(f"\n  compiled in {compile_seconds:.1f} s, simulated in {run_seconds:.2f} s", file=sys.stderr)

    metrics = io.to_jsonable(metrics_lib.named_arrays(result.metrics))
    summary = {
        "scenario": name,
        "dtype": jnp.dtype(dtype).name,
        "metrics": metrics,
        "timing_s": {"compile": compile_seconds, "run": run_seconds},
        "config": doc,
    }
    if study is not None:
        summary["study"] = {"dir": str(args.study), "sample": args.sample, "seed": study["seed"]}
    io.write_json(out_dir / "summary.json", summary)
    written = [out_dir / "summary.json"]
    if result.trajectory is not None:
        traj = metrics_lib.named_arrays(result.trajectory)
        if doc.get("output", {}).get("trajectory", True):
            io.write_npz(out_dir / "trajectory.npz", traj)
            written.append(out_dir / "trajectory.npz")
        if doc.get("output", {}).get("figures", True):
            written += plotting.save_simulation_figures(traj, out_dir, f"({name})")
    print(_metrics_table(metrics))
    if metrics["diverged"]:
        print(f"  DIVERGED at t = {metrics['diverge_time']:.3f} s", file=sys.stderr)
    print("  wrote " + ", ".join(str(p) for p in written), file=sys.stderr)
    return 0


def _study_table(summary: dict) -> str:
    """Failure rate and, for the main metrics, median / p95 / max over the non-diverged samples."""
    failed = summary["diverged"]
    low, high = failed["wilson95"]
    lines = [
        f"  samples {summary['samples']}, diverged {failed['count']} "
        f"({100 * (failed['rate'] or 0):.2f} %, Wilson 95 % interval {100 * low:.2f}-{100 * high:.2f} %)",
        f"  {'metric'.ljust(22)}  {'median':>10}  {'p95':>10}  {'max':>10}",
    ]
    for name in (
        "pos_rms",
        "pos_rms_window",
        "pos_err_max_settled",
        "att_rms_window_deg",
        "att_max_deg",
        "thrust_peak",
    ):
        stats = summary["metrics"][name]
        cells = ["-" if stats[k] is None else f"{stats[k]:.4g}" for k in ("median", "p95", "max")]
        lines.append(f"  {name.ljust(22)}  " + "  ".join(c.rjust(10) for c in cells))
    worst = summary["worst"]
    lines.append(f"  worst by {worst['by']}: samples {', '.join(str(i) for i in worst['indices'])}")
    return "\n".join(lines)


def montecarlo_command(args) -> int:
    """Run ``jaxquad montecarlo`` (module docstring); returns the exit code."""
    if args.devices is not None:
        if args.devices < 1:
            print(f"jaxquad montecarlo: error: --devices = {args.devices}: expected an integer >= 1", file=sys.stderr)
            return 2
        flags = os.environ.get("XLA_FLAGS", "")
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={args.devices}".strip()
    from jaxquad.config import scenario as scenario_lib

    settings = (("samples", args.samples), ("seed", args.seed), ("chunk_size", args.chunk_size))
    overrides = list(args.set) + [f"montecarlo.{k}={v}" for k, v in settings if v is not None]
    try:
        doc = scenario_lib.load(args.config, overrides)
    except scenario_lib.ScenarioError as err:
        return _error("montecarlo", err)

    import jax

    jax.config.update("jax_enable_x64", bool(args.x64))
    import jax.numpy as jnp

    from jaxquad.studies import montecarlo

    dtype = jnp.float64 if args.x64 else jnp.float32
    out_dir = Path(args.out or doc.get("montecarlo", {}).get("dir", "runs/montecarlo"))
    print(
        f"jaxquad montecarlo: scenario {doc.get('name', 'paper')!r}, {jnp.dtype(dtype).name}, "
        f"{jax.device_count()} device(s) ({jax.default_backend()}), process {jax.process_index()} of "
        f"{jax.process_count()}, into {out_dir}",
        file=sys.stderr,
    )
    tic = time.perf_counter()
    try:
        study = montecarlo.montecarlo(doc, out_dir=out_dir, dtype=dtype, progress=True)
    except (scenario_lib.ScenarioError, montecarlo.StudyError) as err:
        return _error("montecarlo", err)
    print(_study_table(study.summary))
    print(
        f"  done in {time.perf_counter() - tic:.1f} s; wrote {out_dir}/summary.json, samples.npz, samples.csv, "
        "envelopes.png, worst.png, metrics.png",
        file=sys.stderr,
    )
    return 0


def _tune_printer(iterations: int, stream=sys.stderr):
    """A ``progress(record)`` callback of ``tune.tune``: iteration, loss, gradient norm, validation
    and ETA, one line per iteration."""
    first = {}

    def report(record):
        first.setdefault("start", (record["iteration"] - 1, record["seconds"]))
        done, seconds = record["iteration"] - first["start"][0], record["seconds"] - first["start"][1]
        # The first iteration of a run also compiles; later ones give the rate.
        rate = seconds / (done - 1) if done > 1 else float("nan")
        eta = rate * (iterations - record["iteration"])
        line = (
            f"  iteration {record['iteration']:4d}/{iterations}  loss {record['loss']:.5g}  "
            f"|grad| {record['grad_norm']:.3g}  {record['seconds']:7.1f} s  ETA {eta:6.0f} s"
        )
        if "validation" in record:
            val = record["validation"]
            line += (
                f"\n    validation: loss {val['loss']:.5g}  position RMS (window) {val['pos_rms_window']:.4g} m  "
                f"diverged {val['diverged']}"
            )
        print(line, file=stream, flush=True)

    return report


def _report_table(report: dict) -> str:
    """The before/after validation table of ``jaxquad tune``'s report."""
    rows = report["validation"]
    names = list(rows)
    metrics = [m for m in rows[names[0]] if m != "samples"]
    lines = ["  " + "metric".ljust(20) + "".join(n.rjust(16) for n in names) + "tuned/default".rjust(15)]
    for metric in metrics:
        ratio = report["ratios_flown"].get(metric)
        lines.append(
            "  "
            + metric.ljust(20)
            + "".join(f"{rows[n][metric]:16.5g}" for n in names)
            + (f"{ratio:15.3f}" if ratio is not None else "".rjust(15))
        )
    return "\n".join(lines)


def tune_command(args) -> int:
    """Run ``jaxquad tune`` (module docstring); returns the exit code."""
    from jaxquad.config import scenario as scenario_lib

    try:
        doc = scenario_lib.load(args.config, args.set)
    except scenario_lib.ScenarioError as err:
        return _error("tune", err)

    import jax

    jax.config.update("jax_enable_x64", bool(args.x64))
    import jax.numpy as jnp

    from jaxquad.app import tune_study
    from jaxquad.studies import tuning as tune

    dtype = jnp.float64 if args.x64 else jnp.float32
    try:
        tune_study.check(doc)
    except (scenario_lib.ScenarioError, tune.TuneError) as err:
        return _error("tune", err)
    out_dir = Path(args.out or scenario_lib.values(doc, "tune")["dir"])
    iterations = scenario_lib.values(doc, "tune")["iterations"]
    print(
        f"jaxquad tune: scenario {doc.get('name', 'paper')!r}, {jnp.dtype(dtype).name}, into {out_dir}"
        + (" (resuming)" if args.resume else ""),
        file=sys.stderr,
    )
    print("  compiling the gradient (the first iteration includes it) ...", file=sys.stderr)
    tic = time.perf_counter()
    try:
        report = tune_study.run(
            doc, out_dir, dtype, resume=args.resume, progress=_tune_printer(iterations), evaluate=not args.no_evaluate
        )
    except (scenario_lib.ScenarioError, tune.TuneError) as err:
        return _error("tune", err)
    if "validation" in report:
        print(_report_table(report))
    print(
        f"  done in {time.perf_counter() - tic:.1f} s; best validated iteration {report['best_iteration']}; wrote "
        f"{out_dir}/gains.toml, history.json, report.json"
        + (", " + ", ".join(report["figures"]) if "figures" in report else ""),
        file=sys.stderr,
    )
    return 0


def compare_command(args) -> int:
    """Run ``jaxquad compare`` (module docstring); returns the exit code."""
    import tomllib

    from jaxquad.config import scenario as scenario_lib
    from jaxquad.studies import compare as compare_lib

    given = {}
    if args.config is not None:
        try:
            given = tomllib.loads(args.config.read_text()).get("compare", {})
        except (OSError, tomllib.TOMLDecodeError) as err:
            return _error("compare", f"--config = {str(args.config)!r}: not a readable TOML file ({err})")
    given.update(
        {
            k: v
            for k, v in (("controllers", args.controllers), ("scenarios", args.scenarios), ("samples", args.samples))
            if v is not None
        }
    )
    if args.out is not None:
        given["dir"] = str(args.out)
    try:
        config = compare_lib.settings(given)
    except (compare_lib.CompareError, scenario_lib.ScenarioError) as err:
        return _error("compare", err)

    import jax

    jax.config.update("jax_enable_x64", bool(args.x64))
    import jax.numpy as jnp

    dtype = jnp.float64 if args.x64 else jnp.float32
    print(
        f"jaxquad compare: {len(config['scenarios'])} scenarios x {len(config['controllers'])} controllers, "
        f"{config['samples']} samples each, {jnp.dtype(dtype).name}, into {config['dir']}",
        file=sys.stderr,
    )
    tic = time.perf_counter()

    def progress(i, n, row):
        elapsed = time.perf_counter() - tic
        eta = f", ETA {elapsed / i * (n - i):.0f} s" if i else ""
        print(
            f"  [{i + 1}/{n}] {row['scenario']}: {row['controller']} ({row['gains']} gains), "
            f"{elapsed:.0f} s elapsed{eta}",
            file=sys.stderr,
        )

    result = compare_lib.compare(config, dtype=dtype, progress=progress)
    print(compare_lib.markdown_table(result.rows))
    print(
        f"  done in {time.perf_counter() - tic:.0f} s; wrote {config['dir']}/comparison.md, comparison.json and "
        "the figures",
        file=sys.stderr,
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="jaxquad", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("simulate", help="simulate one scenario and write its results")
    sim.add_argument("--config", type=Path, action="append", default=None, help=CONFIG_HELP)
    sim.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one scenario key, e.g. --set controller.attitude.mu1=5 (repeatable)",
    )
    sim.add_argument(
        "--gains", type=Path, default=None, help="a gains file (jaxquad tune's gains.toml) laid over the scenario"
    )
    sim.add_argument("--out", type=Path, default=None, help="output directory (default: output.dir)")
    sim.add_argument("--x64", action="store_true", help="simulate in float64 (default float32)")
    sim.add_argument(
        "--study",
        type=Path,
        default=None,
        help="a Monte Carlo study directory: simulate one of its samples (with --sample)",
    )
    sim.add_argument("--sample", type=int, default=None, help="index of the study's sample to simulate")
    sim.set_defaults(handler=simulate)

    mc = sub.add_parser("montecarlo", help="run a Monte Carlo study and write its results")
    mc.add_argument("--samples", type=int, default=None, help="number of samples (default: montecarlo.samples)")
    mc.add_argument("--config", type=Path, action="append", default=None, help=CONFIG_HELP)
    mc.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one scenario key, e.g. --set montecarlo.truth.mass.amplitude.kind=uniform",
    )
    mc.add_argument("--seed", type=int, default=None, help="PRNG seed (default: montecarlo.seed)")
    mc.add_argument(
        "--out", type=Path, default=None, help="study directory (default: montecarlo.dir); rerunning into it resumes"
    )
    mc.add_argument(
        "--chunk-size", type=int, default=None, help="samples per compiled batch (default: montecarlo.chunk_size)"
    )
    mc.add_argument("--x64", action="store_true", help="simulate in float64 (default float32)")
    mc.add_argument("--devices", type=int, default=None, help="split the CPU into this many XLA devices")
    mc.set_defaults(handler=montecarlo_command)

    tn = sub.add_parser("tune", help="tune gains by gradient descent over the scenario's uncertainty")
    tn.add_argument("--config", type=Path, action="append", default=None, help=CONFIG_HELP + "; with [tune] sections")
    tn.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override one key, e.g. --set tune.iterations=20 --set 'tune.bounds.mu1=[1, 50]'",
    )
    tn.add_argument("--out", type=Path, default=None, help="output directory (default: tune.dir)")
    tn.add_argument("--resume", action="store_true", help="continue from the checkpoint in the output directory")
    tn.add_argument("--x64", action="store_true", help="simulate in float64 (default float32)")
    tn.add_argument(
        "--no-evaluate", action="store_true", help="skip the final before/after validation studies and figures"
    )
    tn.set_defaults(handler=tune_command)

    cp = sub.add_parser("compare", help="fly several controllers on the same scenarios and uncertainty samples")
    cp.add_argument(
        "--config",
        type=Path,
        default=None,
        help="TOML file with a [compare] table (controllers, scenarios, samples, gains, log_every, dir)",
    )
    cp.add_argument("--controllers", nargs="+", default=None, help="control laws (controller.kind values)")
    cp.add_argument("--scenarios", nargs="+", default=None, help="library scenario names or scenario files")
    cp.add_argument("--samples", type=int, default=None, help="Monte Carlo samples per row (default 256)")
    cp.add_argument("--out", type=Path, default=None, help="output directory (default: compare.dir)")
    cp.add_argument("--x64", action="store_true", help="simulate in float64 (default float32)")
    cp.set_defaults(handler=compare_command)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.handler(args)


if __name__ == "__main__":
    sys.exit(main())
