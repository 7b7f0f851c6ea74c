"""``jaxquad montecarlo``: a Monte Carlo study of a scenario in a directory (``jaxquad.app.study_dir``)."""

from __future__ import annotations

import math
import os
import shlex
import sys
import threading
import time
from pathlib import Path

from jaxquad.app import failures
from jaxquad.app.commands import CONFIG_HELP, add_overwrite, add_set, dtype_name, error, path

__all__ = ["add_parser", "montecarlo"]

JOIN_SECONDS = 300.0  # how long the processes of a study wait for each other by default (jax.distributed's own)
_JOIN_MARGIN = 30  # s that jax.distributed waits beyond --coordinator-timeout: it aborts the process, without a line
TABLE_METRICS = ("pos_rms", "pos_rms_window", "pos_err_max_settled", "att_rms_window_deg", "att_max_deg", "thrust_peak")


def add_parser(sub) -> None:
    mc = sub.add_parser("montecarlo", help="run a Monte Carlo study and write its results")
    mc.add_argument("--samples", type=int, default=None, help="number of samples (default: montecarlo.samples)")
    mc.add_argument("--config", type=path, action="append", default=None, help=CONFIG_HELP)
    add_set(mc, "--set montecarlo.truth.mass.amplitude.kind=uniform")
    mc.add_argument("--seed", type=int, default=None, help="PRNG seed (default: montecarlo.seed)")
    mc.add_argument(
        "--out", type=path, default=None, help="study directory (default: montecarlo.dir); rerunning into it resumes"
    )
    add_overwrite(mc)
    mc.add_argument(
        "--chunk-size", type=int, default=None, help="samples per compiled batch (default: montecarlo.chunk_size)"
    )
    mc.add_argument("--x64", action="store_true", help="simulate in float64 (default float32)")
    mc.add_argument(
        "--devices", type=int, default=None, help="split the CPU into this many XLA devices (in each process)"
    )
    mc.add_argument(
        "--coordinator",
        default=None,
        metavar="HOST:PORT",
        help="address of process 0 of a study run by several processes",
    )
    mc.add_argument(
        "--num-processes", type=int, default=None, help="number of processes of the study (with --coordinator)"
    )
    mc.add_argument("--process-id", type=int, default=None, help="this process's rank, 0 to N - 1 (with --coordinator)")
    mc.add_argument(
        "--coordinator-timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help=f"how long the processes wait for each other to start (with --coordinator; default {JOIN_SECONDS:g})",
    )
    mc.set_defaults(handler=montecarlo)


_OPTIONS = {"samples": "--samples", "seed": "--seed", "chunk_size": "--chunk-size"}  # [montecarlo] keys they set


def _given_settings(args) -> dict:
    """The ``[montecarlo]`` keys that ``--samples``, ``--seed`` and ``--chunk-size`` set, where given."""
    return {key: value for key in _OPTIONS if (value := getattr(args, key)) is not None}


def _chunking(resolved, asked) -> str:
    """Where the chunk size ``asked`` for is more than the samples need (``montecarlo.chunk_size_for``),
    ``; N samples in one chunk of C`` with the resolved ``[montecarlo]`` section; else nothing."""
    if asked.chunk_size == resolved.chunk_size:
        return ""
    return (
        f"; {resolved.samples} samples in one chunk of {resolved.chunk_size} "
        f"(not {asked.chunk_size}: more than the samples need)"
    )


def _processes_error(args) -> str | None:
    """Why ``--coordinator``, ``--num-processes`` and ``--process-id`` are not accepted, or None."""
    given = (args.coordinator, args.num_processes, args.process_id)
    if all(value is None for value in given):
        if args.coordinator_timeout is not None:
            return f"--coordinator-timeout = {args.coordinator_timeout:g}: expected only with --coordinator"
        return None
    if any(value is None for value in given):
        return "--coordinator, --num-processes and --process-id: expected all three or none"
    host, _, port = args.coordinator.rpartition(":")
    if not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        return f"--coordinator = {args.coordinator!r}: expected HOST:PORT with a port from 1 to 65535"
    if args.num_processes < 1:
        return f"--num-processes = {args.num_processes}: expected an integer >= 1"
    if not 0 <= args.process_id < args.num_processes:
        last = args.num_processes - 1
        return f"--process-id = {args.process_id}: expected an integer from 0 to --num-processes - 1 = {last}"
    if args.coordinator_timeout is not None and not 1 <= args.coordinator_timeout <= 86400:
        return f"--coordinator-timeout = {args.coordinator_timeout:g}: expected seconds from 1 to 86400 (a day)"
    return None


def _join_processes(args) -> None:
    """Connect to the other processes of the study (``jax.distributed``), when ``--coordinator`` is given;
    before the first JAX computation. CPU devices exchange the results through gloo. Says on stderr
    whom it waits for; when they have not all joined within ``--coordinator-timeout``, ends the
    process with one line and the exit code 1 (jax.distributed itself would abort it with a C++
    stack trace, ``_JOIN_MARGIN`` later)."""
    if args.coordinator is None:
        return
    import jax

    seconds = JOIN_SECONDS if args.coordinator_timeout is None else args.coordinator_timeout
    if args.process_id == 0:
        whom = f"the other {args.num_processes - 1} process(es) to join it at {args.coordinator}"
    else:
        whom = f"the coordinator, process 0 of {args.num_processes}, at {args.coordinator}"
    if args.num_processes > 1:  # a study of one process waits for nobody
        print(
            f"jaxquad montecarlo: process {args.process_id} of {args.num_processes} waits up to {seconds:g} s "
            f"for {whom}",
            file=sys.stderr,
            flush=True,
        )

    def give_up() -> None:
        print(
            f"jaxquad montecarlo: stopped waiting: {whom} did not answer within {seconds:g} s; start every process "
            "of the study with the same --coordinator and --num-processes, or raise --coordinator-timeout",
            file=sys.stderr,
            flush=True,
        )
        os._exit(1)

    if jax.config.values.get("jax_cpu_collectives_implementation") is None:  # unset: no CPU collectives
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    watchdog = threading.Timer(seconds, give_up)
    watchdog.daemon = True
    watchdog.start()
    try:
        jax.distributed.initialize(
            args.coordinator,
            num_processes=args.num_processes,
            process_id=args.process_id,
            initialization_timeout=math.ceil(seconds) + _JOIN_MARGIN,
        )
    finally:
        watchdog.cancel()


def _devices_error(devices: int | None) -> str | None:
    """Why ``--devices`` did not act, or None: it splits the CPU, so it does nothing where JAX runs
    on another platform, nor where JAX started its backend in this process before the option was
    read (``jaxquad.app.cli.main`` called in a running program)."""
    import jax

    if devices is None:
        return None
    found, backend = jax.local_device_count(), jax.default_backend()
    if backend != "cpu":
        return f"--devices = {devices}: splits the CPU, but the study runs on {found} {backend} device(s); leave it out"
    if found != devices:
        return (
            f"--devices = {devices}: JAX started in this process with {found} CPU device(s) before the option "
            "could act (XLA reads it once); run jaxquad as a new process"
        )
    return None


def _ready_together() -> None:
    """With several processes, wait until all arrive: process 0 alone prepares the output directory
    (clearing it, removing orphaned temporary files, marking it), and no process reads the study's
    chunks there before it has. Two processes preparing it at once delete each other's temporary
    files."""
    import jax

    if jax.process_count() > 1:
        from jax.experimental import multihost_utils

        multihost_utils.sync_global_devices("jaxquad montecarlo: output directory ready")


def _study_table(summary: dict) -> str:
    """Failure rate and, for the main metrics, median / p95 / max over the non-diverged samples."""
    from jaxquad.app import io

    failed = summary["diverged"]
    low, high = failed["wilson95"]
    lines = [
        f"  samples {summary['samples']}, diverged {failed['count']} "
        f"({100 * (failed['rate'] or 0):.2f} %, Wilson 95 % interval {100 * low:.2f}-{100 * high:.2f} %)",
        f"  {'metric'.ljust(22)}  {'median':>10}  {'p95':>10}  {'max':>10}  unit",
    ]
    for name in TABLE_METRICS:
        stats = summary["metrics"][name]
        cells = [io.number(stats[k], ".4g") for k in ("median", "p95", "max")]
        lines.append(f"  {name.ljust(22)}  " + "  ".join(c.rjust(10) for c in cells) + f"  {summary['units'][name]}")
    worst = summary["worst"]
    ranked = f"samples {', '.join(str(i) for i in worst['indices'])}" if worst["indices"] else "none (all diverged)"
    lines.append(f"  worst by {worst['by']}: {ranked}")
    return "\n".join(lines)


def montecarlo(args) -> int:
    """Run ``jaxquad montecarlo`` (``jaxquad.app.cli``); returns the exit code."""
    if args.devices is not None:
        if args.devices < 1:
            return error("montecarlo", f"--devices = {args.devices}: expected an integer >= 1")
        flags = os.environ.get("XLA_FLAGS", "")
        os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={args.devices}".strip()
    if (message := _processes_error(args)) is not None:
        return error("montecarlo", message)
    from jaxquad.app import run_dir
    from jaxquad.config import files, identity
    from jaxquad.config.keys import ScenarioError

    overrides = list(args.set) + [f"montecarlo.{k}={v}" for k, v in _given_settings(args).items()]
    checks = {"overwrite": args.overwrite, "resume": True, "progress": run_dir.PROGRESS["montecarlo"]}
    try:  # before JAX: the directory and the scenario's settings (the platform's need JAX)
        given = files.merged(args.config, overrides)
        if (out := args.out or files.output_dir(given, "montecarlo")) is not None:
            run_dir.check(out, "--out", "montecarlo", identity.settings(given, dtype=dtype_name(args.x64)), **checks)
    except (ScenarioError, run_dir.RunDirError) as err:
        return error("montecarlo", err)
    from jaxquad.config import scenario as scenario_lib
    from jaxquad.config import study_plan as study_config
    from jaxquad.config import validate as validation

    try:
        given_as = {f"montecarlo.{key}": _OPTIONS[key] for key in _given_settings(args)}
        scenario = validation.validate(given, given_as)  # the files read once
        out_dir = Path(args.out or scenario.montecarlo.dir)
        from jaxquad.app import study_dir

        _join_processes(args)  # before study_config.platform() starts JAX's backend
        if (message := _devices_error(args.devices)) is not None:
            return error("montecarlo", message)
        # What changes a study's bits: a study resumes on the same platform.
        run_settings = identity.settings(scenario, dtype=dtype_name(args.x64), **study_config.platform())
        import jax

        if jax.process_index() == 0:  # one process makes the shared directory ready (_ready_together)
            run_dir.prepare(out_dir, "--out", "montecarlo", run_settings, **checks)
    except (scenario_lib.ScenarioError, run_dir.RunDirError) as err:
        return error("montecarlo", err)

    jax.config.update("jax_enable_x64", bool(args.x64))
    import jax.numpy as jnp

    dtype = jnp.float64 if args.x64 else jnp.float32
    try:
        # the settings that need JAX (device count, dtype, sizes), before the header
        plan = study_dir.fits(study_config.plan(scenario, dtype))
    except scenario_lib.ScenarioError as err:
        return error("montecarlo", err)
    print(
        f"jaxquad montecarlo: scenario {scenario.name!r}, {jnp.dtype(dtype).name}, "
        f"{jax.device_count()} device(s) ({jax.default_backend()}), process {jax.process_index()} of "
        f"{jax.process_count()}, into {out_dir}{_chunking(plan.scenario.montecarlo, scenario.montecarlo)}",
        file=sys.stderr,
    )
    tic = time.perf_counter()
    printer = study_dir.ProgressPrinter() if jax.process_index() == 0 else None  # process 0 reports
    again = f"resume with: jaxquad {shlex.join(args.argv)}"

    def progress(done) -> None:
        if printer is not None:
            printer(done)
        failures.note(f"after chunk {done.chunk + 1} of {done.chunks}; {again}")

    failures.note(f"before its first chunk; {again}")
    _ready_together()
    try:
        blocks = None if printer is None else printer.block
        study = study_dir.run(plan, out_dir, progress=progress, blocks_progress=blocks)
    except (scenario_lib.ScenarioError, study_dir.StudyDirError) as err:
        return error("montecarlo", err)
    if jax.process_index() != 0:
        return 0  # process 0 prints the results and writes the files
    run_dir.finished(out_dir)
    print(_study_table(study.summary))
    print(
        f"  done in {time.perf_counter() - tic:.1f} s; wrote {out_dir}/summary.json, samples.npz, samples.csv, "
        "envelopes.png, worst.png, metrics.png",
        file=sys.stderr,
    )
    return 0
