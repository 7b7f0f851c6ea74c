"""``jaxquad montecarlo``: a Monte Carlo study of a scenario in a directory (``jaxquad.app.study_dir``)."""

from __future__ import annotations

import os
import shlex
import sys
import time
from pathlib import Path

from jaxquad.app import failures
from jaxquad.app.commands import CONFIG_HELP, add_overwrite, add_set, dtype_name, error

__all__ = ["add_parser", "montecarlo"]

TABLE_METRICS = ("pos_rms", "pos_rms_window", "pos_err_max_settled", "att_rms_window_deg", "att_max_deg", "thrust_peak")


def add_parser(sub) -> None:
    mc = sub.add_parser("montecarlo", help="run a Monte Carlo study and write its results")
    mc.add_argument("--samples", type=int, default=None, help="number of samples (default: montecarlo.samples)")
    mc.add_argument("--config", type=Path, action="append", default=None, help=CONFIG_HELP)
    add_set(mc, "--set montecarlo.truth.mass.amplitude.kind=uniform")
    mc.add_argument("--seed", type=int, default=None, help="PRNG seed (default: montecarlo.seed)")
    mc.add_argument(
        "--out", type=Path, default=None, help="study directory (default: montecarlo.dir); rerunning into it resumes"
    )
    add_overwrite(mc)
    mc.add_argument(
        "--chunk-size", type=int, default=None, help="samples per compiled batch (default: montecarlo.chunk_size)"
    )
    mc.add_argument("--x64", action="store_true", help="simulate in float64 (default float32)")
    mc.add_argument("--devices", type=int, default=None, help="split the CPU into this many XLA devices")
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
    mc.set_defaults(handler=montecarlo)


def _processes_error(args) -> str | None:
    """Why ``--coordinator``, ``--num-processes`` and ``--process-id`` are not accepted, or None."""
    given = (args.coordinator, args.num_processes, args.process_id)
    if all(value is None for value in given):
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
    return None


def _join_processes(args) -> None:
    """Connect to the other processes of the study (``jax.distributed``), when ``--coordinator`` is given;
    before the first JAX computation. CPU devices exchange the results through gloo."""
    if args.coordinator is None:
        return
    import jax

    if jax.config.values.get("jax_cpu_collectives_implementation") is None:  # unset: no CPU collectives
        jax.config.update("jax_cpu_collectives_implementation", "gloo")
    jax.distributed.initialize(args.coordinator, num_processes=args.num_processes, process_id=args.process_id)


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
        f"  {'metric'.ljust(22)}  {'median':>10}  {'p95':>10}  {'max':>10}",
    ]
    for name in TABLE_METRICS:
        stats = summary["metrics"][name]
        cells = [io.number(stats[k], ".4g") for k in ("median", "p95", "max")]
        lines.append(f"  {name.ljust(22)}  " + "  ".join(c.rjust(10) for c in cells))
    worst = summary["worst"]
    lines.append(f"  worst by {worst['by']}: samples {', '.join(str(i) for i in worst['indices'])}")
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
    from jaxquad.config import files
    from jaxquad.config.keys import ScenarioError

    settings = (("samples", args.samples), ("seed", args.seed), ("chunk_size", args.chunk_size))
    overrides = list(args.set) + [f"montecarlo.{k}={v}" for k, v in settings if v is not None]
    checks = {"overwrite": args.overwrite, "resume": True, "progress": run_dir.PROGRESS["montecarlo"]}
    try:  # before JAX: the directory and the scenario's settings (the platform's need JAX)
        given = files.merged(args.config, overrides)
        if (out := args.out or files.output_dir(given, "montecarlo")) is not None:
            run_dir.check(out, "--out", "montecarlo", run_dir.settings_of(given, dtype_name(args.x64)), **checks)
    except (ScenarioError, run_dir.RunDirError) as err:
        return error("montecarlo", err)
    from jaxquad.config import scenario as scenario_lib

    try:
        doc = scenario_lib.load(args.config, overrides)
        out_dir = Path(args.out or scenario_lib.values(doc, "montecarlo")["dir"])
        from jaxquad.app import study_dir

        _join_processes(args)  # before study_dir.platform() starts JAX's backend
        # What changes a study's bits (study_dir.identity): a study resumes on the same platform.
        run_settings = {**run_dir.settings_of(doc, dtype_name(args.x64)), **study_dir.platform()}
        import jax

        if jax.process_index() == 0:  # one process makes the shared directory ready (_ready_together)
            run_dir.prepare(out_dir, "--out", "montecarlo", run_settings, **checks)
    except (scenario_lib.ScenarioError, run_dir.RunDirError) as err:
        return error("montecarlo", err)

    jax.config.update("jax_enable_x64", bool(args.x64))
    import jax.numpy as jnp

    dtype = jnp.float64 if args.x64 else jnp.float32
    try:
        study_dir.resolved(doc, dtype)  # the settings that need JAX (device count, dtype, sizes), before the header
    except scenario_lib.ScenarioError as err:
        return error("montecarlo", err)
    print(
        f"jaxquad montecarlo: scenario {doc.get('name', 'paper')!r}, {jnp.dtype(dtype).name}, "
        f"{jax.device_count()} device(s) ({jax.default_backend()}), process {jax.process_index()} of "
        f"{jax.process_count()}, into {out_dir}",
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
        study = study_dir.run(doc, out_dir, dtype, progress=progress)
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
