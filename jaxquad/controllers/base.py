"""The controller interface: a pair of pure functions, like optax's ``GradientTransformation``.

A controller factory closes over static options and the controller's *nominal* model (never the
true ``m(t)``, ``J(t)``) and returns ``Controller(init, step)``:

* ``init(gains) -> state``: the controller's internal state (adaptive estimates) at t = 0.
* ``step(gains, state, plant_state, reference, t) -> (command, state_rate, diagnostics)``: the
  command to apply, the time derivative of the internal state (continuous-time adaptation laws),
  and a ``Diagnostics`` record of what the controller computed.
* ``estimates(state) -> (position_estimate, attitude_estimate)``: the two Vector3s the rollout
  logs as ``psi_hat`` and ``Lambda_hat`` (a law's adaptive estimates, or another internal state
  its docstring names); zeros for a law without internal state.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp

from jaxquad.math.quaternion import Quaternion
from jaxquad.math.vector import Vector3

__all__ = ["Controller", "Diagnostics", "no_estimates"]


def no_estimates(state):
    """The ``estimates`` of a law without internal state: two zero Vector3s (the rollout casts them)."""
    del state
    zero = Vector3.full(0.0, jnp.float32)
    return zero, zero


class Controller(NamedTuple):
    """``init(gains) -> state``, ``step(gains, state, x, ref, t) -> (command, state_rate, diagnostics)``
    and ``estimates(state) -> (Vector3, Vector3)`` (module docstring)."""

    init: Callable
    step: Callable
    estimates: Callable = no_estimates


class Diagnostics(NamedTuple):
    """What a controller reports at one evaluation (all at time t).

    Attributes:
        pos_des: Vector3, desired position p_d in {I} [m].
        quat_des: Quaternion, desired attitude Q_d, body to inertial [-].
        omega_des: Vector3, desired angular velocity ω_d in the desired body frame [rad/s].
        s_bar: Vector3, sliding variable s̄ [rad/s] (zeros for a law without one).
        guard: () 1.0 where the singularity guard limited the command, else 0.0.

    The rollout scores the true errors ``p − p_d`` and ``angle(Q_d* ⊗ Q)`` from these.
    """

    pos_des: Vector3
    quat_des: Quaternion
    omega_des: Vector3
    s_bar: Vector3
    guard: jnp.ndarray
