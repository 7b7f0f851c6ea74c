"""Where the gradient's worst case and CMA-ES's part: the flown and the smooth surrogate law's costs on
the segment between their worst cases, and a line scan along the smooth gradient at the gradient's.

    python benchmarks/worst_case_surrogate.py [--knots 32] [--out benchmarks/results/worst_case_surrogate.json]

On the default scenario's search (mass and force, ``--knots`` each, float32), the gradient method runs
200 iterations and sep-CMA-ES 1,200 generations (budgets of iterations: the result does not depend on
the machine's speed). Then both laws fly z(t) = (1 − t) z_gradient + t z_cmaes for t in [−0.25, 1.25],
and z_gradient + a d for a in [−0.4, 0.4] rad, d the smooth gradient there scaled to a largest
component of 1; the count of sign changes of the cost's differences along that line says how rough
each law's cost is. Prints the numbers and writes them, with both worst cases' z, as JSON.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--knots", type=int, default=32)
    parser.add_argument("--out", type=Path, default=HERE / "results" / "worst_case_surrogate.json")
    args = parser.parse_args()
    from jaxquad.sim import xla_flags

    xla_flags.configure()
    import jax
    import jax.numpy as jnp
    import numpy as np

    import jaxquad as jq
    from jaxquad.app import io
    from jaxquad.config import worst_case_plan
    from jaxquad.studies import worst_case
    from jaxquad.studies.worst_case.problem import ascent_direction

    scenario = jq.load().with_({"worst_case.knots": args.knots})
    plan = worst_case_plan.plan(scenario, jnp.float32)
    problem = plan.problem
    gradient = worst_case.run(worst_case.make(problem, plan.settings, jnp.float32), worst_case.Budget(None, 200))
    sep = dataclasses.replace(plan.settings, method="sep_cmaes")
    cmaes = worst_case.run(worst_case.make(problem, sep, jnp.float32), worst_case.Budget(None, 1200))
    flown = worst_case.scores(problem)
    smooth = jax.jit(jax.vmap(lambda z: worst_case.cost(problem.smooth, problem.box, problem.objective, z)[0]))

    def both(points):
        z = jnp.asarray(np.stack(points), jnp.float32)
        return np.asarray(flown(z)[0], np.float64), np.asarray(smooth(z), np.float64)

    t = np.linspace(-0.25, 1.25, 31)
    segment = both([(1 - s) * gradient.z + s * cmaes.z for s in t])
    _, grad = jax.jit(ascent_direction(problem))(jnp.asarray(gradient.z)[None])
    direction = np.asarray(grad[0]) / np.abs(np.asarray(grad[0])).max()
    a = np.linspace(-0.4, 0.4, 41)
    line = both([gradient.z + step * direction for step in a])
    changes = [int(np.sum(np.diff(np.sign(np.diff(cost))) != 0)) for cost in line]
    at = lambda s: int(np.argmin(np.abs(t - s)))
    result = {
        "knots": args.knots,
        "dims": problem.box.dims,
        "gradient": {"flown": segment[0][at(0.0)], "smooth": segment[1][at(0.0)], "z": gradient.z},
        "sep_cmaes": {"flown": segment[0][at(1.0)], "smooth": segment[1][at(1.0)], "z": cmaes.z},
        "segment": {"t": t, "flown": segment[0], "smooth": segment[1]},
        "line": {"step_rad": a, "flown": line[0], "smooth": line[1]},
        "line_sign_changes": {"flown": changes[0], "smooth": changes[1], "of": len(a) - 2},
    }
    io.write_json(args.out, result)
    for name in ("gradient", "sep_cmaes"):
        flown_cost, smooth_cost = result[name]["flown"], result[name]["smooth"]
        print(f"{name:10} worst case: flown {flown_cost:.4f} m, smooth surrogate {smooth_cost:.4f} m")
    print(f"along the smooth gradient the differences change sign {changes[0]} (flown), {changes[1]} (smooth) times")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
