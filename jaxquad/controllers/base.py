"""The controller interface: a pair of pure functions, like optax's ``GradientTransformation``.

A controller factory closes over static options and the controller's *nominal* model (never the
true ``m(t)``, ``J(t)``) and returns ``Controller(init, step)``:

* ``init(gains) -> state``: the controller's internal state at t = 0: its adaptive estimates, a
  NamedTuple of the law's own (empty for a law without any), which the rollout logs as
  ``Trajectory.estimates`` and reports as ``Metrics.estimates_final``.
* ``step(gains, state, plant_state, reference, t) -> (command, state_rate, diagnostics)``: the
  command to apply, the time derivative of the internal state (continuous-time adaptation laws),
  and a ``Diagnostics`` record of what the controller computed.

A cascade law (``outer_loop.cascade``) also gives its two loops apart, ``Loops(outer, inner)``, so
that a rollout can run them at their own rates (``sim.closed_loop``, ``integration.rates``):

* ``outer(gains, state, plant_state, reference, t) -> (held, {field: rate})``: the position loop,
  what it hands the attitude loop (held between its updates) and the rates of its own state fields;
* ``inner(gains, state, plant_state, held) -> (command, {field: rate}, diagnostics)``: the attitude
  loop on the held values and its own measurement.

``step`` is the two in turn at one instant, the state rate the union of their fields' rates.

``t`` [s] is the time on the reference's clock, and a law uses it only through the reference: in
float64 it is the run's time; below float64 the rollout hands the time since the current epoch
with the reference rebased to it (``jaxquad.sim.time_loop``), which is the same curve at the same
instant.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax.numpy as jnp

from jaxquad.math.quaternion import Quaternion
from jaxquad.math.vector import Vector3

__all__ = ["Controller", "Diagnostics", "Loops"]


class Loops(NamedTuple):
    """A cascade's position loop ``outer`` and attitude loop ``inner``, apart (module docstring)."""

    outer: Callable
    inner: Callable


class Controller(NamedTuple):
    """``init(gains) -> state`` and ``step(gains, state, x, ref, t) -> (command, state_rate, diagnostics)``;
    ``loops``: a cascade's Loops (None: a law whose loops do not run apart) (module docstring)."""

    init: Callable
    step: Callable
    loops: Loops | None = None


class Diagnostics(NamedTuple):
    """What a controller reports at one evaluation (all at time t).

    Attributes:
        pos_des: Vector3, desired position p_d in {I} [m].
        quat_des: Quaternion, desired attitude Q_d, body to inertial [-].
        omega_des: Vector3, desired angular velocity ω_d in the desired body frame [rad/s].
        surface: Vector3, the law's sliding variable [rad/s] (QASMC's s̄, the Euler FTSMC's s; zeros
            for a law without one).
        guard: () 1.0 where the singularity guard limited the command, else 0.0.

    The rollout scores the true errors ``p − p_d`` and ``angle(Q_d* ⊗ Q)`` from these.
    """

    pos_des: Vector3
    quat_des: Quaternion
    omega_des: Vector3
    surface: Vector3
    guard: jnp.ndarray
