"""External disturbances: a force in {I} and a torque in {B}, each component a Signal of time.

    m(t) v̇ = m(t) g e3 − ℑ R(Q) e3 + f_d(t),     J(t) ω̇ = (J ω) × ω + τ − J̇ ω + τ_d(t)

A component can be constant (a steady wind load), sinusoidal, a step, or a gust: first-order
filtered noise with the Dryden spectrum (``jaxquad.plant.signals.filtered_noise``), drawn from a PRNG
key. Unknown to the controller. ``Plant.disturbance = None`` (the default scenario) adds none.
"""

from __future__ import annotations

from typing import NamedTuple

from jaxquad.math.vector import Vector3
from jaxquad.plant import signals

__all__ = ["Disturbance", "at"]


class Disturbance(NamedTuple):
    """``force``: Vector3 of Signals, f_d in {I} [N]; ``torque``: Vector3 of Signals, τ_d in {B} [N m]."""

    force: Vector3
    torque: Vector3


def at(disturbance: Disturbance, t):
    """``(f_d(t), τ_d(t))`` as Vector3s [N], [N m]; t: () [s]."""
    evaluate = lambda column: Vector3(*(signals.value(s, t) for s in column))
    return evaluate(disturbance.force), evaluate(disturbance.torque)
