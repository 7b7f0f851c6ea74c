"""float32 against float64 on the default scenario: every metric, and the round-off floor of the
chattering metrics.

    python benchmarks/precision.py [--out benchmarks/results/precision.json]

The default scenario (100 s, RK4, dt = 1 ms) runs in float32 and in float64, and the table gives
each metric of both with their relative difference (largest over a metric's components, relative
to the float64 value; absolute where that is 0).

The chattering metrics (torque variation per second, s̄ sign flips per second) count step-to-step
changes. In float64 these are the command's smooth variation; any round-off adds its own per-step
change, so a float32 run cannot match them to 10 %. Their floors are measured along the float64
run's final window, step by step, by evaluating the control law there again (``law_along``):

* ``float64 law``: the float64 law at the float64 states: it reproduces the float64 run's metrics,
  which checks that the evaluation sees what the rollout saw;
* ``storage floor``: the float64 law at those states rounded to float32: the price of holding the
  state in float32 alone;
* ``evaluation floor``: the float32 law at the rounded states, on the float32 rollout's clock
  (``time_loop.clock``): the round-off of one float32 evaluation of the law, with no feedback. A
  float32 closed loop that does not amplify its round-off sits at this floor;
* ``evaluation, plain time``: the same with the reference evaluated at t = k·dt in float32, as
  before the epoch clock of ``time_loop``: the jitter of the rounded phase Ω t.

``--x64`` is implied (both precisions run in one process). The JSON is written atomically.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from simulate import _environment, _loadavg, _log

RESULTS = Path(__file__).resolve().parent / "results"
CHATTERING = ("torque_variation_rate", "surface_flip_rate")
FLOORS = ("float64 law", "storage floor", "evaluation floor", "evaluation, plain time")


def _states(trajectory, steps, controller_state0, dtype, rounded: bool):
    """The PlantState and controller state logged at ``steps`` (int array), as ``dtype`` arrays, each value
    first rounded to float32 where ``rounded``."""
    import jax.numpy as jnp

    from jaxquad.math.quaternion import Quaternion
    from jaxquad.math.vector import Vector3
    from jaxquad.plant.dynamics import PlantState

    def column(values):
        values = np.asarray(values)[steps]
        return jnp.asarray(values.astype(np.float32) if rounded else values, dtype)

    vector = lambda a: Vector3(*(column(a[:, i]) for i in range(3)))
    q = trajectory.quat
    x = PlantState(
        pos=vector(trajectory.pos),
        vel=vector(trajectory.vel),
        quat=Quaternion(*(column(q[:, i]) for i in range(4))),
        omega=vector(trajectory.omega),
    )
    fields = [
        vector(logged) if isinstance(initial, Vector3) else column(logged)
        for initial, logged in zip(controller_state0, trajectory.estimates, strict=True)
    ]
    return x, type(controller_state0)(*fields)


def law_along(setup, trajectory, steps, dtype, rounded: bool, epoch_clock: bool = True):
    """``(torque (N, 3) [N m], s̄ (N, 3) [rad/s])`` of ``setup``'s law (built in ``dtype``) evaluated at
    the states that ``trajectory`` (logged at every step) holds at ``steps`` (N,), at the times the
    rollout's controller sees (``time_loop.clock``; ``epoch_clock=False``: t = k·step as is). The
    torque is the command, before the vehicle's limits (the default scenario never reaches them). The
    gains and the reference are arguments of the compiled evaluation, as in a rollout: as constants,
    XLA would fold the reference's frequencies into the time's products and hide the phase's rounding."""
    import jax
    import jax.numpy as jnp

    from jaxquad.sim.closed_loop import ClosedLoop
    from jaxquad.sim.time_loop import clock

    x, c = _states(trajectory, steps, setup.controller.init(setup.gains), dtype, rounded)

    def evaluate(gains, ref, x, c, k):
        loop = ClosedLoop(setup.controller, setup.config, gains, setup.plant, ref)
        on_clock, t = clock(loop, k, dtype) if epoch_clock else (loop, k.astype(dtype) * loop.config.step)
        command, _, diagnostics = setup.controller.step(on_clock.gains, c, x, on_clock.ref, t)
        return command.torque.stack(), diagnostics.surface.stack()

    evaluate_all = jax.jit(jax.vmap(evaluate, in_axes=(None, None, 0, 0, 0)))
    torque, surface = evaluate_all(setup.gains, setup.reference, x, c, jnp.asarray(steps, jnp.int32))
    return np.asarray(torque, np.float64), np.asarray(surface, np.float64)


def chattering(torque, surface, window_seconds: float) -> dict:
    """The window's chattering metrics of a sequence of steps, as ``jaxquad.sim.metrics`` counts them:
    ``Σ|τ_k − τ_{k−1}|`` per axis and sign flips of s̄ over the three axes, per second."""
    flips = np.sum(surface[1:] * surface[:-1] < 0.0)
    return {
        "torque_variation_rate": np.sum(np.abs(np.diff(torque, axis=0)), axis=0) / window_seconds,
        "surface_flip_rate": np.asarray(flips / window_seconds),
    }


def _relative(a, b) -> float:
    """Largest relative difference of ``a`` to ``b`` over the components (absolute where b is 0)."""
    a, b = np.atleast_1d(np.asarray(a, np.float64)), np.atleast_1d(np.asarray(b, np.float64))
    scale = np.where(b == 0.0, 1.0, np.abs(b))
    return float(np.max(np.abs(a - b) / scale))


def measure() -> dict:
    """Both runs' metrics, their relative differences and the chattering metrics' floors (module
    docstring), as plain lists and floats."""
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    from jaxquad.config import scenario
    from jaxquad.sim import metrics as metrics_lib
    from jaxquad.sim.rollout import Simulator

    doc = scenario.load()
    setups = {name: scenario.build(doc, dtype) for name, dtype in (("float32", jnp.float32), ("float64", jnp.float64))}
    metrics, trajectory = {}, None
    for name, setup in setups.items():
        config = dataclasses.replace(setup.config, log_every=1 if name == "float64" else 0)
        result = Simulator(setup.controller, config).run(setup.gains, setup.plant, setup.reference, setup.x0)
        metrics[name] = {
            key: value
            for key, value in metrics_lib.named_arrays(result.metrics).items()
            if key not in ("diverged", "diverge_time")
        }
        trajectory = result.trajectory if name == "float64" else trajectory
    config = setups["float64"].config
    window = config.window
    steps = np.arange(window.window_start, window.n_steps)
    window_seconds = config.metrics_window
    cases = {
        "float64 law": (setups["float64"], jnp.float64, False, True),
        "storage floor": (setups["float64"], jnp.float64, True, True),
        "evaluation floor": (setups["float32"], jnp.float32, True, True),
        "evaluation, plain time": (setups["float32"], jnp.float32, True, False),
    }
    floors = {
        case: chattering(*law_along(setup, trajectory, steps, dtype, rounded, epoch_clock), window_seconds)
        for case, (setup, dtype, rounded, epoch_clock) in cases.items()
    }
    rows = {
        key: {
            "float64": np.asarray(metrics["float64"][key]).tolist(),
            "float32": np.asarray(metrics["float32"][key]).tolist(),
            "relative_difference": _relative(metrics["float32"][key], metrics["float64"][key]),
        }
        for key in metrics["float64"]
    }
    for key in CHATTERING:
        for case in FLOORS:
            rows[key][case] = np.asarray(floors[case][key]).tolist()
        rows[key]["float32_over_evaluation_floor"] = float(
            np.max(np.asarray(metrics["float32"][key]) / np.asarray(floors["evaluation floor"][key]))
        )
    return rows


def _format(value) -> str:
    values = np.atleast_1d(np.asarray(value, np.float64))
    text = ", ".join(f"{v:.4g}" for v in values)
    return text if values.size == 1 else f"({text})"


def table(rows: dict) -> str:
    """The metrics table, then the chattering metrics' floors."""
    lines = ["| metric | float64 | float32 | relative difference |", "|---|---|---|---|"]
    lines += [
        f"| {key} | {_format(row['float64'])} | {_format(row['float32'])} | {row['relative_difference']:.2e} |"
        for key, row in rows.items()
    ]
    lines += ["", "| chattering metric | float64 run | float32 run | " + " | ".join(FLOORS) + " |"]
    lines += ["|---|---|---|" + "---|" * len(FLOORS)]
    lines += [
        f"| {key} | {_format(rows[key]['float64'])} | {_format(rows[key]['float32'])} | "
        + " | ".join(_format(rows[key][case]) for case in FLOORS)
        + " |"
        for key in CHATTERING
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=RESULTS / "precision.json", help="JSON output")
    args = parser.parse_args(argv)
    from jaxquad.sim import xla_flags

    xla_flags.configure()
    started, load_before = datetime.datetime.now(datetime.UTC), _loadavg()
    _log("precision: the default scenario in float32 and float64, and the chattering floors ...")
    rows = measure()
    print(table(rows))
    from jaxquad.app import io

    io.write_json(args.out, {**_environment("precision", "full", started, load_before), "metrics": rows})
    _log(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
