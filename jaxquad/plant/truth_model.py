"""Truth models for the unknown time-varying mass and inertia.

Each uncertain scalar parameter follows ``value(t) = nominal · (1 + s(t))``, where the relative
variation ``s(t)`` is a ``jaxquad.plant.signals.Signal`` (constant, sinusoid, step, random walk, or a
mix), e.g. the default scenario's ``m(t) = m0 (1 + 0.2 sin 0.5t)``. ``J̇(t)`` is exact, by
``jax.jvp`` of ``J(t)``.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxquad.math.vector import Vector3
from jaxquad.plant import signals
from jaxquad.plant.signals import Signal

__all__ = ["TruthModel", "factor", "nominal_truth", "paper_truth", "true_parameters"]


class TruthModel(NamedTuple):
    """The plant's true mass and inertia as functions of time (unknown to the controller).

    Attributes:
        mass: Signal, relative variation of m(t)/m0 − 1 [-].
        inertia: Vector3 of Signals, one per principal axis of {B}: J_ii(t)/J0_ii − 1 [-].
    """

    mass: Signal
    inertia: Vector3


def factor(variation: Signal, t):
    """``1 + s(t)``: the parameter's value relative to its nominal; t: () [s] -> () [-]."""
    return 1.0 + signals.value(variation, t)


def true_parameters(truth: TruthModel, nominal_mass, nominal_inertia, t):
    """True ``m(t)`` [kg], ``diag J(t)`` [kg m²] and ``diag J̇(t)`` [kg m²/s] (Vector3s) at time t [s]."""
    mass = nominal_mass * factor(truth.mass, t)

    def inertia_of_time(time):
        return Vector3(*(j0 * factor(s, time) for j0, s in zip(nominal_inertia, truth.inertia)))

    inertia, inertia_rate = jax.jvp(inertia_of_time, (t,), (jnp.ones_like(t),))
    return mass, inertia, inertia_rate


def paper_truth(dtype=jnp.float64) -> TruthModel:
    """Default scenario: ``m = m0(1 + 0.2 sin 0.5t)``, ``J_ii = J0_ii(1 + 0.2 sin(0.7t + φ_i))``, φ = (0, 1, 2)."""
    return TruthModel(
        mass=signals.sinusoid(0.2, 0.5, 0.0, dtype=dtype),
        inertia=signals.per_axis(signals.sinusoid, 0.2, 0.7, (0.0, 1.0, 2.0), dtype=dtype),
    )


def nominal_truth(dtype=jnp.float64) -> TruthModel:
    """No uncertainty: ``m(t) = m0`` and ``J(t) = J0``."""
    return TruthModel(mass=signals.constant(dtype=dtype), inertia=signals.per_axis(signals.constant, 0.0, dtype=dtype))
