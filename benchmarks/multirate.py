"""Cost of the multi-rate loop per plant step against the single-rate sampled loop at the same plant step.

    python benchmarks/multirate.py [--samples 64] [--repeats 5] [--out benchmarks/results/multirate.json]

The ``crazyflie`` preset (RK4 at 1 kHz, its delay and sensor noise, 30 s, float32), a batch of
``--samples`` perturbed samples (``benchmarks/simulate.py``'s), flown in one process:

* ``sampled``: the single-rate sampled mode, both loops every 2 ms (``integration.rates.position = 500``);
* ``multirate``: the preset's own rates, the position loop at 100 Hz, the attitude loop at 500 Hz
  (``integration.rates.position = 100``).

Each is compiled first, then timed in turn ``--repeats`` times (the two meet the same machine); the
table gives the best time per plant step and sample and the ratio multirate / sampled. The position
loop (QABC with its exact ω_d, ω̇_d by forward-mode jets) is most of a control step's work, so the
multi-rate loop, which runs it a fifth as often, should cost less, not more.
"""

from __future__ import annotations

import argparse
import datetime
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from simulate import _environment, _loadavg, _perturbed_batch

CASES = {"sampled": {"integration.rates.position": 500.0}, "multirate": {"integration.rates.position": 100.0}}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--samples", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "results" / "multirate.json")
    args = parser.parse_args(argv)
    from jaxquad.sim import xla_flags

    xla_flags.configure()
    import jax
    import jax.numpy as jnp

    import jaxquad as jq
    from jaxquad.app import io
    from jaxquad.config import scenario as scenario_lib
    from jaxquad.sim.simulator import Simulator

    started, load = datetime.datetime.now(datetime.UTC), _loadavg()
    programs = {}
    for name, changes in CASES.items():
        scenario = jq.load(["crazyflie"]).with_({"integration.duration": args.duration, **changes})
        setup = scenario_lib.build(scenario, jnp.float32)
        plant, x0 = _perturbed_batch(setup, args.samples, jnp.float32, 0)
        sim = Simulator(setup.controller, setup.config)
        run = lambda sim=sim, setup=setup, plant=plant, x0=x0: sim.run_batch(setup.gains, plant, setup.reference, x0)
        tic = time.perf_counter()
        jax.block_until_ready(run().metrics)
        programs[name] = {
            "run": run,
            "compile_s": time.perf_counter() - tic,
            "plant_steps": round(args.duration / 1e-3),
        }
        print(f"  {name}: compiled and run once in {programs[name]['compile_s']:.1f} s", file=sys.stderr, flush=True)
    times = {name: [] for name in programs}
    for _ in range(args.repeats):
        for name, program in programs.items():
            tic = time.perf_counter()
            jax.block_until_ready(program["run"]().metrics)
            times[name].append(time.perf_counter() - tic)
    per_step = {name: min(times[name]) / (programs[name]["plant_steps"] * args.samples) for name in programs}
    ratio = per_step["multirate"] / per_step["sampled"]
    rows = [
        f"| {name} | {min(times[name]):.3f} | {1e9 * per_step[name]:.1f} | {programs[name]['compile_s']:.1f} |"
        for name in programs
    ]
    table = "\n".join(
        [
            "| case | best run [s] | per plant step and sample [ns] | first call (compile + run) [s] |",
            "|---|---|---|---|",
            *rows,
            "",
            f"multirate / sampled per plant step: {ratio:.3f}",
        ]
    )
    print(table)
    result = {
        "environment": _environment("multirate", "float32", started, load),
        "samples": args.samples,
        "duration_s": args.duration,
        "repeats": args.repeats,
        "times_s": times,
        "per_plant_step_s": per_step,
        "ratio_multirate_to_sampled": ratio,
        "compile_s": {name: program["compile_s"] for name, program in programs.items()},
    }
    io.write_json(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
