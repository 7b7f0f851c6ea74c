"""The plant flown open loop: given rotor-speed commands instead of a controller.

What a model is checked by against another's (a peer simulator, a flight log): the same rotor
commands, each held over one plant step (zero-order hold), through ``rotors.actuation`` and the true
plant's field (``closed_loop.vehicle_field``: truth model, disturbance, the rotors' drag), with the
quaternion renormalised after each step as a rollout does.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxquad.math import quaternion as quat
from jaxquad.plant import rotors
from jaxquad.plant.dynamics import PlantState
from jaxquad.sim.closed_loop import Plant, vehicle_field
from jaxquad.sim.integrators import INTEGRATORS

__all__ = ["fly"]


def fly(plant: Plant, x0: PlantState, commands, dt, integrator: str = "rk4") -> PlantState:
    """The plant's states under rotor-speed ``commands`` from ``x0`` at t = 0.

    Args:
        plant: Plant with a rotor model (``plant.rotors``).
        x0: PlantState at t = 0, its ``rotor_speed`` (4,) [rad/s] included.
        commands: (N, 4) commanded rotor speeds [rad/s], command k held over [k dt, (k + 1) dt).
        dt: () plant step [s].
        integrator: a key of ``integrators.INTEGRATORS``.

    Returns:
        PlantState whose leaves have a leading axis of N + 1: x0 and the state after each step.
    """
    if plant.rotors is None:
        raise ValueError("open_loop.fly: plant.rotors = None: expected a rotor model, which takes rotor-speed commands")
    integrate = INTEGRATORS[integrator]
    dt = jnp.asarray(dt, x0.pos.x.dtype)

    def step(x, indexed):
        k, command = indexed

        def field(x, t):
            applied, rate = rotors.actuation(plant.rotors, x, command)
            return vehicle_field(plant, x, applied, rate, t), None

        x, _ = integrate(field, x, k.astype(dt.dtype) * dt, dt)
        x = x._replace(quat=quat.normalize(x.quat))
        return x, x

    _, states = jax.lax.scan(step, x0, (jnp.arange(commands.shape[0]), commands))
    return jax.tree.map(lambda first, rest: jnp.concatenate([first[None], rest]), x0, states)
