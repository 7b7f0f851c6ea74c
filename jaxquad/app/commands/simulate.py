"""``jaxquad simulate``: one scenario, or one sample of a Monte Carlo study, with its metrics and figures."""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

from jaxquad.app.commands import CONFIG_HELP, add_overwrite, add_set, dtype_name, error, path

__all__ = ["add_parser", "simulate"]


def add_parser(sub) -> None:
    sim = sub.add_parser("simulate", help="simulate one scenario and write its results")
    sim.add_argument("--config", type=path, action="append", default=None, help=CONFIG_HELP)
    add_set(sim, "--set controller.attitude.mu1=5")
    sim.add_argument(
        "--gains", type=path, default=None, help="a gains file (jaxquad tune's gains.toml) laid over the scenario"
    )
    sim.add_argument("--out", type=path, default=None, help="output directory (default: output.dir)")
    add_overwrite(sim)
    sim.add_argument("--x64", action="store_true", help="simulate in float64 (default float32)")
    sim.add_argument(
        "--study",
        type=path,
        default=None,
        help="a Monte Carlo study directory: simulate one of its samples (with --sample)",
    )
    sim.add_argument("--sample", type=int, default=None, help="index of the study's sample to simulate")
    sim.add_argument(
        "--record-every",
        type=float,
        default=None,
        metavar="SECONDS",
        help="interval of the records in trajectory.npz and the figures, a multiple of the step (sets "
        "output.log_every; the metrics use every step)",
    )
    sim.set_defaults(handler=simulate)


def _progress_printer(total_steps: int, step_seconds: float, stream=None, clock=time.perf_counter):
    """A ``progress(step)`` callback showing percent, simulated time, elapsed time and (after step 0)
    the ETA on a ``progress.Line``; its clock starts at the first call (step 0), after compilation,
    and step ``total_steps`` is the last."""
    from jaxquad.app.progress import Line

    line, start = Line(stream, clock), None

    def report(step):
        nonlocal start
        step = int(step)
        start = clock() if start is None else start
        elapsed = clock() - start
        fraction = step / total_steps
        eta = f"   ETA {elapsed * (1.0 - fraction) / fraction:6.1f} s" if fraction > 0 else ""
        text = f"  simulating {100 * fraction:5.1f} %  t = {step * step_seconds:7.2f} s   elapsed {elapsed:6.1f} s{eta}"
        line.show(text, last=step >= total_steps)

    return report


def _metrics_table(metrics: dict, units: dict) -> str:
    """One row per metric: its name, value and unit (``metrics.units``; "-": none)."""
    from jaxquad.app import io

    def fmt(value):
        if isinstance(value, list):
            return "(" + ", ".join(fmt(v) for v in value) + ")"
        return str(value) if isinstance(value, bool) else io.number(value, ".4g")

    values = {k: fmt(v) for k, v in metrics.items()}
    width, value_width = max(len(k) for k in metrics), max(len(v) for v in values.values())
    return "\n".join(f"  {k.ljust(width)}  {v.ljust(value_width)}  {units[k]}" for k, v in values.items())


def _scenario_and_precision(args, given: dict | None):
    """(scenario, x64, study) of ``jaxquad simulate``: from --config/--set (merged into ``given``), or
    from --study/--sample."""
    from jaxquad.app import study_dir
    from jaxquad.config import scenario as scenario_lib
    from jaxquad.config import validate as validation

    if args.study is None:
        if args.sample is not None:
            raise scenario_lib.ScenarioError(f"--sample = {args.sample}: expected --study DIR with it")
        assert given is not None  # _check_output merged the files
        return validation.validate(given), bool(args.x64), None
    if args.config is not None or args.set or args.gains is not None:
        raise scenario_lib.ScenarioError(
            "--study: expected no --config, --gains or --set with it (the study fixes the scenario)"
        )
    study = study_dir.read_study(args.study)
    if args.x64 and study["dtype"] != "float64":
        raise scenario_lib.ScenarioError(f"--x64: the study fixes the dtype ({study['dtype']}); leave --x64 out")
    if args.sample is None:
        raise scenario_lib.ScenarioError(f"--sample: required with --study (an integer in [0, {study['samples']}))")
    if not 0 <= args.sample < study["samples"]:
        raise scenario_lib.ScenarioError(
            f"--sample = {args.sample}: expected an integer in [0, {study['samples']}) (the study's samples)"
        )
    return scenario_lib.validate(study["config"]), study["dtype"] == "float64", study


def _recorded(setup, scenario, seconds) -> tuple:
    """``(setup, scenario)`` with ``output.log_every`` the steps of ``--record-every`` ``seconds`` (None:
    unchanged); ScenarioError unless it is a multiple of the step that divides the duration."""
    if seconds is None:
        return setup, scenario
    from jaxquad.config.keys import ScenarioError
    from jaxquad.studies import montecarlo

    try:
        steps = montecarlo.record_steps(setup.config, seconds, "--record-every")
    except montecarlo.StudyError as err:
        raise ScenarioError(str(err)) from None
    log_every = steps if setup.config.log_every else 0  # output.trajectory = false: no records
    setup = setup._replace(config=dataclasses.replace(setup.config, log_every=log_every))
    return setup, scenario.with_({"output.log_every": steps})


def _check_size(lowered, config) -> None:
    """TooLargeError (``app.memory``) when the logged trajectory of the traced rollout would not fit in memory."""
    import jax

    from jaxquad.app import memory

    trajectory = lowered.out_info.trajectory
    if trajectory is not None:
        nbytes = sum(leaf.size * leaf.dtype.itemsize for leaf in jax.tree.leaves(trajectory))
        memory.check_fits(
            f"the logged trajectory ({config.n_steps // config.log_every} records)",
            nbytes,
            f"raise output.log_every (now {config.log_every}) or shorten integration.duration",
        )


def _lowered(setup):
    """The rollout of ``setup`` as programs run chunk by chunk, lowered (``time_loop.chunked``: progress
    from Python, so that the persistent compilation cache keeps them); TooLargeError when its
    trajectory would not fit in memory."""
    from jaxquad.sim import time_loop

    programs = time_loop.chunked(setup.controller, setup.config, setup.gains, setup.plant, setup.reference, setup.x0)
    _check_size(programs.finish, setup.config)
    return programs


def _run(setup, lowered, progress):
    """The compiled rollout and its result: ``(result, compile_seconds, run_seconds)``."""
    import jax

    config = setup.config
    arguments = (setup.gains, setup.plant, setup.reference, setup.x0)
    print("  compiling ...", file=sys.stderr)
    tic = time.perf_counter()
    compiled = lowered.compile()
    compile_seconds = time.perf_counter() - tic
    tic = time.perf_counter()
    result = jax.block_until_ready(compiled(*arguments, progress=progress))
    run_seconds = time.perf_counter() - tic
    progress(config.n_steps)
    print(f"  compiled in {compile_seconds:.1f} s, simulated in {run_seconds:.2f} s", file=sys.stderr)
    return result, compile_seconds, run_seconds


def _write(result, output, out_dir: Path, name: str, summary: dict) -> list:
    """summary.json, trajectory.npz (``output.trajectory``) and the figures (``output.figures``); the paths."""

    from jaxquad.app import io, plotting
    from jaxquad.sim import metrics as metrics_lib

    io.write_json(out_dir / "summary.json", summary)
    written = [out_dir / "summary.json"]
    if result.trajectory is not None:
        traj = metrics_lib.named_arrays(result.trajectory)
        if output.trajectory:
            io.write_npz(out_dir / "trajectory.npz", traj)
            written.append(out_dir / "trajectory.npz")
        if output.figures:
            written += plotting.save_simulation_figures(traj, out_dir, name)
    return written


def _check_output(args) -> dict | None:
    """The output directory's checks that need neither JAX nor a validated scenario (``run_dir.check``);
    the merged files of ``--config``, ``--gains`` and ``--set`` (None with ``--study``)."""
    from jaxquad.app import run_dir
    from jaxquad.config import files, identity

    doc = None
    if args.study is not None:
        out, settings = (args.out or args.study / f"sample_{args.sample}"), None
    else:
        doc = files.merged(args.config, args.set, args.gains)
        out = args.out or files.output_dir(doc, "output")
        settings = identity.settings(doc, dtype=dtype_name(args.x64))
    if out is not None and (args.study is None or args.sample is not None):
        run_dir.check(out, "--out", "simulate", settings, overwrite=args.overwrite)
    return doc


def simulate(args) -> int:
    """Run ``jaxquad simulate`` (``jaxquad.app.cli``); returns the exit code."""
    from jaxquad.app import run_dir
    from jaxquad.config.keys import ScenarioError

    try:
        given = _check_output(args)
    except (ScenarioError, run_dir.RunDirError) as err:
        return error("simulate", err)
    from jaxquad.app import study_dir
    from jaxquad.config import identity, study_plan
    from jaxquad.config import scenario as scenario_lib

    try:
        scenario, x64, study = _scenario_and_precision(args, given)
        default_dir = args.study / f"sample_{args.sample}" if study else scenario.output.dir
        out_dir = Path(args.out or default_dir)
        settings = identity.settings(scenario, dtype=dtype_name(x64))
        if study is not None:
            settings["study"] = {"dir": str(args.study.resolve()), "sample": args.sample}
        run_dir.prepare(out_dir, "--out", "simulate", settings, overwrite=args.overwrite)
    except (scenario_lib.ScenarioError, study_dir.StudyDirError, run_dir.RunDirError) as err:
        return error("simulate", err)

    import jax

    jax.config.update("jax_enable_x64", x64)
    import jax.numpy as jnp

    from jaxquad.app import io
    from jaxquad.sim import metrics as metrics_lib

    dtype = jnp.float64 if x64 else jnp.float32
    name = scenario.name
    try:
        setup = scenario_lib.build(scenario, dtype)
        if study is not None:
            setup = study_plan.sample_setup(scenario, setup, args.sample)
        setup, scenario = _recorded(setup, scenario, args.record_every)
    except scenario_lib.ScenarioError as err:
        return error("simulate", err)
    if study is not None:
        name = f"{name}, sample {args.sample}"
    config = setup.config
    progress = _progress_printer(config.n_steps, config.step)
    try:
        lowered = _lowered(setup)
    except scenario_lib.ScenarioError as err:  # a TooLargeError
        return error("simulate", err)
    print(
        f"jaxquad simulate: scenario {name!r}, {config.duration:g} s, "
        f"{config.n_steps} steps of {config.step:g} s ({config.integrator}, {config.mode}), "
        f"{jnp.dtype(dtype).name}",
        file=sys.stderr,
    )
    result, compile_seconds, run_seconds = _run(setup, lowered, progress)
    metrics = io.available(io.to_jsonable(metrics_lib.named_arrays(result.metrics)))
    units = metrics_lib.units(result.metrics.estimates_final)
    summary = {
        "scenario": name,
        "dtype": jnp.dtype(dtype).name,
        "metrics": metrics,
        "units": units,
        "timing_s": {"compile": compile_seconds, "run": run_seconds},
        "config": scenario.document(),
    }
    if study is not None:
        summary["study"] = {"dir": str(args.study), "sample": args.sample, "seed": study["seed"]}
    written = _write(result, scenario.output, out_dir, name, summary)
    run_dir.finished(out_dir)
    print(_metrics_table(metrics, units))
    if metrics["diverged"]:
        print(f"  diverged at t = {metrics['diverge_time']:.3f} s", file=sys.stderr)
    print("  wrote " + ", ".join(str(p) for p in written), file=sys.stderr)
    return 0
