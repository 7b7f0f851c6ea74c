"""crazyflow flying its own controller on a figure-8, for the throughput benchmark (its own venv).

    VENV/bin/python benchmarks/crazyflow_peer.py --batch B --steps N --repeats R [--dt 1e-3]  (crazyflow_env.VENV)

Runs in crazyflow's virtual environment (``throughput.py`` makes it on first use), not jaxquad's: it
imports only crazyflow, JAX, NumPy and the benchmarks' timing helper (``simulate._best_of``, standard
library at import), and prints one JSON object on stdout. B worlds of one
Crazyflie each (crazyflow's default drone, first-principles dynamics with rotor speeds), RK4 at
``1/dt`` Hz, crazyflow's Mellinger cascade (state → attitude → force/torque → rotor speeds) at the
same rate, so the command is computed once per step and held over it. The worlds are sharded over
all host devices (``crazyflow.sim.sharding.world_mesh``). The setpoint is jaxquad's default
figure-8 (the "paper" reference) with z up and its centre 3 m above the floor, fed to the state
controller at every step inside one jitted ``lax.scan`` through crazyflow's functional API; the
only metric is the running sum of ‖p − p_d‖², as in ``ceiling.py``. The initial positions are the
reference's start plus a normal(0, 0.5 m) offset per axis; crazyflow's mass is one parameter shared
by all worlds, so it is not dispersed.

The measurement is the best of R identical calls after a first that compiles, each ended by
``jax.block_until_ready``.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
from simulate import _best_of

# jaxquad's default reference with z up: p_d = centre + amplitude sin(frequency t), per axis
CENTER = np.array([0.0, 0.0, 3.0])
AMPLITUDE = np.array([3.0, 1.5, 1.0])
FREQUENCY = np.array([0.3, 0.6, 0.15])


def setpoint(t, n_worlds: int):
    """crazyflow's state command (n_worlds, 1, 16) at time ``t``: position, velocity and acceleration
    of the figure-8, level attitude (quaternion x, y, z, w), zero body rate; and p_d (3,)."""
    arg = FREQUENCY * t
    pos = CENTER + AMPLITUDE * jnp.sin(arg)
    vel = AMPLITUDE * FREQUENCY * jnp.cos(arg)
    acc = -AMPLITUDE * FREQUENCY**2 * jnp.sin(arg)
    level = jnp.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], pos.dtype)
    command = jnp.concatenate([pos, vel, acc, level])
    return jnp.broadcast_to(command, (n_worlds, 1, 16)), pos


def build(batch: int, dt: float):
    """The crazyflow Sim of ``batch`` worlds at 1/dt Hz, sharded over all devices, with dispersed
    initial positions."""
    from crazyflow.control import Control
    from crazyflow.sim import Sim
    from crazyflow.sim.integration import Integrator
    from crazyflow.sim.sharding import world_mesh

    freq = int(round(1.0 / dt))
    sim = Sim(
        n_worlds=batch,
        n_drones=1,
        control=Control.state,
        integrator=Integrator.rk4,
        freq=freq,
        state_freq=freq,
        attitude_freq=freq,
        force_torque_freq=freq,
        device="cpu",
        mesh=world_mesh(jax.devices()),
    )
    offset = np.random.default_rng(0).normal(0.0, 0.5, (batch, 1, 3))
    pos = jnp.asarray(CENTER + offset, sim.data.states.pos.dtype)
    sim.data = sim.data.replace(states=sim.data.states.replace(pos=pos))
    return sim


def flight(sim, n_steps: int):
    """A jitted function ``data -> (data after n_steps, per-world sum of ‖p − p_d‖² (batch,))``."""
    from crazyflow.sim import functional

    single_step = sim.build_step_fn()
    dt = 1.0 / sim.freq

    def step(carry, k):
        data, squared = carry
        command, pos_des = setpoint(k * dt, sim.n_worlds)
        squared = squared + jnp.sum((data.states.pos[:, 0] - pos_des) ** 2, axis=-1)
        data = single_step(functional.state_control(data, command), n_steps=1)
        return (data, squared), None

    @jax.jit
    def fly(data):
        squared = jnp.zeros(sim.n_worlds, data.states.pos.dtype)
        (data, squared), _ = jax.lax.scan(step, (data, squared), jnp.arange(n_steps))
        return data, squared

    return fly


def measure(batch: int, n_steps: int, dt: float, repeats: int) -> dict:
    """Build, compile (first call) and time (the best of ``repeats`` calls) the flight; the rate and its
    context."""
    sim = build(batch, dt)
    fly = flight(sim, n_steps)
    tic = time.perf_counter()
    jax.block_until_ready(fly(sim.data))
    first = time.perf_counter() - tic
    seconds, runs, (data, squared) = _best_of(lambda: fly(sim.data), repeats)
    return {
        "crazyflow_version": importlib.metadata.version("crazyflow"),
        "jax_version": jax.__version__,
        "devices": jax.device_count(),
        "dtype": str(data.states.pos.dtype),
        "batch": batch,
        "steps": n_steps,
        "dt_s": 1.0 / sim.freq,
        "first_call_s": first,
        "run_s": seconds,
        "runs_s": runs,
        "sample_steps_per_s": batch * n_steps / seconds,
        "pos_rms_m": float(np.sqrt(np.mean(np.asarray(squared)) / n_steps)),
        "finite": bool(np.all(np.isfinite(np.asarray(data.states.pos)))),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--batch", type=int, required=True)
    parser.add_argument("--steps", type=int, required=True)
    parser.add_argument("--dt", type=float, default=1e-3)
    parser.add_argument("--repeats", type=int, required=True, help="timed calls after the compiling one")
    args = parser.parse_args(argv)
    sys.stdout.write(json.dumps(measure(args.batch, args.steps, args.dt, args.repeats)) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
