"""The searched uncertainty: knot signals of the plant's uncertain channels, bounded by a box.

A worst-case search varies the knots (``plant.signals.knots``: N values per scalar channel, equally
spaced over [0, T], smoothstep-joined) of the channels it is given, in this order:

    mass     1 scalar:  m(t)/m0 − 1                      [-]     (truth.mass)
    inertia  3 scalars: J_ii(t)/J0_ii − 1, i = x, y, z   [-]     (truth.inertia, {B})
    force    3 scalars: f_d(t) in {I}                    [N]     (disturbance.force)
    torque   3 scalars: τ_d(t) in {B}                    [N m]   (disturbance.torque)

A searched channel's signal replaces the one the scenario gives it; the others keep theirs. The box
is ``|v_c,i| ≤ b_c`` per scalar channel c, and the search variables z (C, N) are unconstrained:

    v = b ⊙ sin(z)

maps every z into the box and reaches its faces exactly (at z = ±π/2), with a derivative that does
not vanish inside it, and since each path value is a convex combination of two knots the whole path
keeps ``|s_c(t)| ≤ b_c`` at every t, not only at the knots. A uniform knot in the box is
``z = arcsin(u)``, u ~ U(−1, 1).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad.math.vector import Vector3
from jaxquad.plant import disturbances, signals
from jaxquad.sim.rollout import Plant

__all__ = ["CHANNELS", "Box", "knot_times", "plant_with", "uniform", "values"]

# Scalar components of each channel, in the order the search lays them out.
CHANNELS = {"mass": 1, "inertia": 3, "force": 3, "torque": 3}


@dataclass(frozen=True)
class Box:
    """The searched channels, their knots and bounds (static: a program is compiled per Box).

    Attributes:
        channels: names of ``CHANNELS``, in its order.
        bound: (C,) b_c per scalar channel (C = the channels' components), in the signal's unit.
        knots: N knots per scalar channel (>= 2).
        horizon: T [s]: the knots lie at i T / (N − 1).
    """

    channels: tuple
    bound: tuple
    knots: int
    horizon: float

    @property
    def shape(self) -> tuple:
        """``(C, N)``: the search variables' shape."""
        return (len(self.bound), self.knots)

    @property
    def dims(self) -> int:
        """C · N: the dimension of the search."""
        return len(self.bound) * self.knots

    def labels(self) -> list:
        """A name per scalar channel: ``mass``, ``inertia.x``, ..., ``torque.z``."""
        return [
            name if CHANNELS[name] == 1 else f"{name}.{axis}"
            for name in self.channels
            for axis in "xyz"[: CHANNELS[name]]
        ]


def values(box: Box, z):
    """The knot values ``b ⊙ sin(z)`` (module docstring); z (C, N) -> (C, N)."""
    return jnp.asarray(box.bound, z.dtype)[:, None] * jnp.sin(z)


def uniform(box: Box, key, count: int, dtype):
    """``count`` points z (count, C, N) whose knot values are uniform in the box."""
    return jnp.arcsin(jax.random.uniform(key, (count, *box.shape), dtype, -1.0, 1.0))


def knot_times(box: Box) -> np.ndarray:
    """(N,) times of the knots [s]."""
    return np.linspace(0.0, box.horizon, box.knots)


def plant_with(box: Box, plant: Plant, knot_values) -> Plant:
    """``plant`` with each searched channel's signal replaced by its knots; knot_values (C, N) in the
    signals' units (``values``)."""
    dtype = knot_values.dtype
    rows = iter(range(knot_values.shape[0]))
    knotted = lambda: signals.knots(knot_values[next(rows)], 0.0, box.horizon, dtype)
    made: dict[str, Any] = {
        name: knotted() if CHANNELS[name] == 1 else Vector3(*(knotted() for _ in range(3))) for name in box.channels
    }
    truth = plant.truth._replace(
        mass=made.get("mass", plant.truth.mass), inertia=made.get("inertia", plant.truth.inertia)
    )
    disturbance = plant.disturbance
    if "force" in made or "torque" in made:
        none = signals.per_axis(signals.constant, 0.0, dtype=dtype)
        force = disturbance.force if disturbance is not None else none
        torque = disturbance.torque if disturbance is not None else none
        disturbance = disturbances.Disturbance(made.get("force", force), made.get("torque", torque))
    return plant._replace(truth=truth, disturbance=disturbance)
