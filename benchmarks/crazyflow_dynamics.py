"""crazyflow's cf2x_L250 flown open loop on given rotor commands, for ``tests/test_crazyflow.py`` (its own venv).

    VENV/bin/python benchmarks/crazyflow_dynamics.py IN.npz OUT.npz      (VENV: crazyflow_env.VENV)

Runs in crazyflow's virtual environment (``crazyflow_env.python()`` makes it), in float64, and imports
only crazyflow, JAX and NumPy. ``IN.npz`` holds crazyflow's state at t = 0 in its own frames and units
(``pos``, ``vel`` [m, m/s] in its z-up world frame, ``quat`` scalar last, body to world, ``ang_vel``
[rad/s] in its FLU body frame, ``rotor_vel`` [RPM]), ``commands`` (N, 4) [RPM], each held over one step,
and ``dt`` [s]. ``OUT.npz`` holds two flights of those commands, each (N + 1, 17) rows of
[pos, quat, vel, ang_vel, rotor_vel] from the initial state:

* ``field``: crazyflow's first-principles vector field (``crazyflow.dynamics.first_principles.dynamics``
  with its cf2x_L250 parameters) integrated by the classical RK4 method on the state vector, the
  quaternion renormalised after each step: the scheme jaxquad's plant steps by, so that the two
  differ by their models and round-off alone;
* ``sim``: crazyflow's own ``Sim`` (first-principles dynamics, its RK4, which advances the attitude by
  the exponential of the stages' mean body rate) at 1/dt Hz with ``Control.rotor_vel``: the commands
  are clipped to its motor limits (``rotor_vel_limits``), which they stay within.

and the versions of crazyflow and JAX.
"""

from __future__ import annotations

import importlib.metadata
import sys

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

DRONE = "cf2x_L250"
FIELDS = ("pos", "quat", "vel", "ang_vel", "rotor_vel")
SIZES = (3, 4, 3, 3, 4)


def _split(state: np.ndarray) -> dict:
    parts = np.split(state, np.cumsum(SIZES)[:-1])
    return dict(zip(FIELDS, parts))


def by_field(x0: np.ndarray, commands: np.ndarray, dt: float) -> np.ndarray:
    """crazyflow's vector field, classical RK4, the quaternion renormalised after each step."""
    from crazyflow.dynamics.core import parametrize
    from crazyflow.dynamics.first_principles import dynamics

    field = parametrize(dynamics, DRONE)

    def rate(state, command):
        s = _split(state)
        pos_dot, quat_dot, vel_dot, ang_vel_dot, rotor_dot = field(
            s["pos"], s["quat"], s["vel"], s["ang_vel"], command, rotor_vel=s["rotor_vel"]
        )
        return np.concatenate([pos_dot, quat_dot, vel_dot, ang_vel_dot, rotor_dot])

    states = [x0]
    for command in commands:
        y = states[-1]
        k1 = rate(y, command)
        k2 = rate(y + 0.5 * dt * k1, command)
        k3 = rate(y + 0.5 * dt * k2, command)
        k4 = rate(y + dt * k3, command)
        y = y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        y[3:7] /= np.linalg.norm(y[3:7])
        states.append(y)
    return np.stack(states)


def by_sim(x0: np.ndarray, commands: np.ndarray, dt: float) -> np.ndarray:
    """crazyflow's ``Sim`` at 1/dt Hz, its RK4, one world, one drone."""
    from crazyflow.control import Control
    from crazyflow.sim import Sim
    from crazyflow.sim.integration import Integrator

    sim = Sim(drone=DRONE, control=Control.rotor_vel, integrator=Integrator.rk4, freq=int(round(1.0 / dt)))
    start = {name: jnp.asarray(value[None, None]) for name, value in _split(x0).items()}
    sim.data = sim.data.replace(states=sim.data.states.replace(**start))
    states = [x0]
    for command in commands:
        sim.rotor_vel_control(np.asarray(command)[None, None])
        sim.step(1)
        s = sim.data.states
        states.append(np.concatenate([np.asarray(getattr(s, name))[0, 0] for name in FIELDS]))
    return np.stack(states)


def main(argv: list) -> None:
    given = np.load(argv[0])
    x0 = np.concatenate([given[name] for name in FIELDS]).astype(np.float64)
    commands, dt = np.asarray(given["commands"], np.float64), float(given["dt"])
    np.savez(
        argv[1],
        field=by_field(x0, commands, dt),
        sim=by_sim(x0, commands, dt),
        crazyflow=importlib.metadata.version("crazyflow"),
        jax=jax.__version__,
    )


if __name__ == "__main__":
    main(sys.argv[1:])
