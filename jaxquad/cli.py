"""Command line: ``jaxquad simulate``.

``jaxquad simulate [--config FILE] [--set key=value ...] [--out DIR] [--x64]`` runs one scenario
(the built-in "paper" scenario by default), shows progress, prints a table of metrics and writes
DIR/summary.json, DIR/trajectory.npz and the figures.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

__all__ = ["main"]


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
        stream.write(f"\r  simulating {100 * fraction:5.1f} %  t = {step * step_seconds:7.2f} s   "
                     f"elapsed {elapsed:6.1f} s   ETA {eta:6.1f} s ")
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


def simulate(args) -> int:
    """Run ``jaxquad simulate`` (module docstring); returns the exit code."""
    from jaxquad import scenario as scenario_lib

    try:
        doc = scenario_lib.load(args.config, args.set)
    except scenario_lib.ScenarioError as err:
        print(f"jaxquad simulate: error: {err}", file=sys.stderr)
        return 2

    import jax

    jax.config.update("jax_enable_x64", bool(args.x64))
    import jax.numpy as jnp
    import numpy as np

    from jaxquad import io, plotting
    from jaxquad.rollout import rollout

    dtype = jnp.float64 if args.x64 else jnp.float32
    setup = scenario_lib.build(doc, dtype)
    out_dir = Path(args.out or doc.get("output", {}).get("dir", "runs/paper"))
    config = setup.config
    print(f"jaxquad simulate: scenario {doc.get('name', 'paper')!r}, {config.duration:g} s, "
          f"{config.n_steps} steps of {config.step:g} s ({config.integrator}, {config.mode}), "
          f"{jnp.dtype(dtype).name}", file=sys.stderr)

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

    metrics = io.to_jsonable(result.metrics._asdict())
    summary = {
        "scenario": doc.get("name", "paper"),
        "dtype": jnp.dtype(dtype).name,
        "metrics": metrics,
        "timing_s": {"compile": compile_seconds, "run": run_seconds},
        "config": doc,
    }
    io.write_json(out_dir / "summary.json", summary)
    written = [out_dir / "summary.json"]
    if result.trajectory is not None:
        traj = {k: np.asarray(v) for k, v in result.trajectory._asdict().items()}
        if doc.get("output", {}).get("trajectory", True):
            io.write_npz(out_dir / "trajectory.npz", traj)
            written.append(out_dir / "trajectory.npz")
        if doc.get("output", {}).get("figures", True):
            written += plotting.save_simulation_figures(traj, out_dir, f"({doc.get('name', 'paper')})")
    print(_metrics_table(metrics))
    if metrics["diverged"]:
        print(f"  DIVERGED at t = {metrics['diverge_time']:.3f} s", file=sys.stderr)
    print("  wrote " + ", ".join(str(p) for p in written), file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="jaxquad", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    sim = sub.add_parser("simulate", help="simulate one scenario and write its results")
    sim.add_argument("--config", type=Path, default=None, help="scenario TOML file (default: built-in 'paper')")
    sim.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                     help="override one scenario key, e.g. --set controller.attitude.mu1=5 (repeatable)")
    sim.add_argument("--out", type=Path, default=None, help="output directory (default: output.dir)")
    sim.add_argument("--x64", action="store_true", help="simulate in float64 (default float32)")
    sim.set_defaults(handler=simulate)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    return args.handler(args)


if __name__ == "__main__":
    sys.exit(main())
