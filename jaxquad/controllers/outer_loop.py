"""QABC's position loop as the outer loop of a cascade, and ``cascade``, the combinator that wires it
into an attitude loop (both cascade laws, ``cascade.qabc_qasmc`` and ``euler_fts.euler_fts``, are made by it).

The attitude loop needs its desired attitude c and the first two rates of c (``Target``), in the
coordinates it is written in (``Coordinates``: the quaternion Q_d with ω_d, ω̇_d, or the Euler angles
η_d with η̇_d, η̈_d). The position loop makes c from (p, v, ψ̂, t), and both rates come exactly by
forward-mode AD (D27) along the controller's nominal vector field on ``y = (p, v, ψ̂, Q, ω)``:

    ṗ = v,   v̇ = g e3 − (ℑ/m0) R(Q) e3,   ψ̂̇ = η ∘ ṽ²,   Q̇ = ½ Q ⊗ [0, ω],   ω̇ = 0

    ċ = jvp(c, f),   c̈ = jvp(ċ, f),   for Q_d:  ω_d = 2 vec(Q_d* ⊗ Q̇_d),   ω̇_d = 2 vec(Q_d* ⊗ Q̈_d)

c̈ needs v̈, hence Ṙ = R[ω]× (the state ω) but never ω̇, so the ω̇ entry of f does not matter and
there is no algebraic loop with τ. ``PositionOptions.feedforward`` chooses how: ``"staged"``
(``feedforward.staged``: closed-form p_d^(k), one jvp of the law, second order only over the law
and the command, with ω_d, ω̇_d in closed form from the jets of F and ψ_d where the coordinates give a
``path``, ``attitude_rates``) or ``"nested_jvp"`` (``feedforward.along``, reference derivatives as
jvps of p_d(t) itself), the oracle, which gives the same values to round-off.

The contract of ``cascade(outer, inner, state_type)``, for a law's gains ``(position, attitude)``
(leaves are () arrays, components of Vector3s and Quaternions; a batch adds the same leading axes):

* state: one flat NamedTuple ``state_type`` (the law's adaptive estimates, ``Trajectory.estimates``)
  whose fields are the outer loop's, ``psi_hat`` ψ̂ [1/s] (Vector3, {I}) and ``mass_hat`` m̂ () [kg],
  and the inner loop's; each loop reads its own fields by name and returns a dict of theirs, their
  values (init) or their rates (step).
* the outer loop hands the inner loop a ``Target`` in the inner loop's ``Coordinates``, at time t [s]:
  c with its two rates, either Q_d (Quaternion, body to inertial) with ω_d [rad/s] and ω̇_d [rad/s²]
  (Vector3s in the desired body frame), or η_d (ZYX Euler angles, Vector3) [rad] with η̇_d [rad/s] and
  η̈_d [rad/s²]; the thrust ℑ () [N], made with m̂ in place of m0; ṽ (Vector3, {I}) [m/s]; p_d
  (Vector3, {I}) [m]; and the guard flag () (1.0 where the singularity guard limited F).
* the inner loop returns the body torque τ (Vector3, {B}) [N m], its fields' rates and its sliding
  variable (Vector3) [rad/s]; the law's command is ``Command(ℑ, τ)``, and its Diagnostics take Q_d and
  ω_d from ``Coordinates.diagnose``.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax.numpy as jnp

from jaxquad import trajectories
from jaxquad.controllers import feedforward, qabc
from jaxquad.controllers.base import Controller, Diagnostics, Loops
from jaxquad.controllers.thrust_vector import limited_command, reference_motions, thrust_vector
from jaxquad.math.vector import Vector3
from jaxquad.plant.dynamics import Command

__all__ = ["AttitudeLoop", "Coordinates", "PositionLoop", "Target", "cascade", "desired", "position_loop"]


class Coordinates(NamedTuple):
    """How an attitude loop writes its desired attitude c.

    Attributes:
        attitude: ``attitude(vehicle, Q_d, F, ψ_d) -> c`` of the position loop's Q_d (Quaternion), F after
            the guard (Vector3, {I}) [m/s²] and ψ_d () [rad].
        diagnose: ``diagnose(c, rate) -> (Q_d, ω_d)`` for ``Diagnostics``.
        rates: ``rates(c, ċ, c̈) -> (rate, rate_dot)``, the Target's rates from the nested jvps
            (``feedforward.body_rates`` for Q_d; ``None``: ċ, c̈ as they are).
        path: ``path(vehicle, options, (F, Ḟ, F̈), (ψ_d, ψ̇_d, ψ̈_d), attitude_command) -> (c, rate,
            rate_dot, (ℑ, F after the guard, guard))`` in closed form from the jets of F before the guard
            and of ψ_d (``attitude_rates`` for Q_d; ``None``: ``feedforward.along_path`` of the command).
        attitude_command: the kind of ``qabc.attitude_command`` behind c (``None``: the position options').
    """

    attitude: Callable
    diagnose: Callable
    rates: Callable | None = None
    path: Callable | None = None
    attitude_command: str | None = None


class Target(NamedTuple):
    """What the outer loop hands the inner loop at time t (module docstring).

    Attributes:
        attitude: c, the desired attitude in the inner loop's Coordinates (Q_d, or η_d [rad]).
        rate: ω_d [rad/s] in the desired body frame, or η̇_d [rad/s] (Vector3).
        rate_dot: ω̇_d [rad/s²] in the desired body frame, or η̈_d [rad/s²] (Vector3).
        thrust: () ℑ [N]; vel_err: ṽ (Vector3, {I}) [m/s]; pos_des: p_d (Vector3, {I}) [m]; guard: () flag.
    """

    attitude: Any
    rate: Vector3
    rate_dot: Vector3
    thrust: jnp.ndarray
    vel_err: Vector3
    pos_des: Vector3
    guard: jnp.ndarray


class PositionLoop(NamedTuple):
    """``init(gains) -> {field: value}`` and ``step(gains, state, x, ref, t, coordinates) -> (Target,
    {field: rate})`` of an outer loop (module docstring)."""

    init: Callable
    step: Callable


class AttitudeLoop(NamedTuple):
    """``init(gains) -> {field: value}``, ``step(gains, state, x, target) -> (τ, {field: rate}, surface)``
    and the ``coordinates`` of its Target (module docstring)."""

    init: Callable
    step: Callable
    coordinates: Coordinates


def desired(
    vehicle,
    options: qabc.PositionOptions,
    gains: qabc.PositionGains,
    coordinates: Coordinates,
    y,
    ref,
    t,
    omega_dot=None,
) -> Target:
    """The Target of the position loop at ``y = (p, v, ψ̂, Q, ω)``, with its exact rates (module docstring).

    Args:
        vehicle: the nominal Vehicle (m0, g), or the one with m̂ in place of m0 (``qabc.believed_vehicle``).
        options: qabc.PositionOptions (static).
        gains: qabc.PositionGains.
        coordinates: the attitude loop's Coordinates (static).
        y: tuple (p [m], v [m/s], ψ̂ [1/s] (Vector3s in {I}), Q (Quaternion), ω [rad/s] (Vector3, {B})).
        ref: trajectories.Reference.
        t: () time [s].
        omega_dot: the ω̇ entry of the oracle's nominal field (default 0); the rates do not depend on it.
    """
    kind = coordinates.attitude_command or options.attitude_command
    if options.feedforward == "staged":

        def command(accel, yaw):
            q_des, aux = limited_command(vehicle, options, accel, yaw, kind)
            return coordinates.attitude(vehicle, q_des, aux[1], yaw), aux

        path: Callable | None = None
        if coordinates.path is not None:
            path = lambda accel, yaw: coordinates.path(vehicle, options, accel, yaw, kind)
        law = lambda y, r: qabc.virtual_control_at(gains, options.law, y, r)
        field = lambda y, command_aux, vel_err: qabc.nominal_rates(vehicle, gains, y, command_aux[0], vel_err)
        motions = reference_motions(ref, t)
        (c, rate, rate_dot, (thrust, _, guard)), vel_err = feedforward.staged(
            law, command, field, y, motions, trajectories.yaw_derivatives(ref, t), path
        )
        return Target(c, rate, rate_dot, thrust, vel_err, motions[0].pos, guard)

    def outer(y, t):
        law = lambda r: qabc.virtual_control_at(gains, options.law, y, r)
        target, vel_err = thrust_vector(vehicle, options, law, ref, t, kind)
        c = coordinates.attitude(vehicle, target.quat_des, target.accel, target.yaw)
        return c, (target.thrust, vel_err, target.pos_des, target.guard)

    nominal_field = qabc.nominal_field(outer, vehicle, gains, omega_dot)
    c, c_dot, c_ddot, (thrust, vel_err, pos_des, guard) = feedforward.along(outer, nominal_field, y, t)
    rate, rate_dot = (c_dot, c_ddot) if coordinates.rates is None else coordinates.rates(c, c_dot, c_ddot)
    return Target(c, rate, rate_dot, thrust, vel_err, pos_des, guard)


def position_loop(vehicle, options: qabc.PositionOptions) -> PositionLoop:
    """QABC's position loop for the nominal ``vehicle`` (m0, g) as an outer loop; its fields are ``psi_hat``
    ψ̂ and ``mass_hat`` m̂ (``qabc.psi_hat_rate``, ``qabc.mass_hat_rate``; m0 throughout when γm = 0)."""

    def init(gains: qabc.PositionGains) -> dict:
        return {"psi_hat": gains.psi_hat0, "mass_hat": vehicle.mass}

    def step(gains: qabc.PositionGains, state, x, ref, t, coordinates: Coordinates):
        y = (x.pos, x.vel, state.psi_hat, x.quat, x.omega)
        believed = qabc.believed_vehicle(options, vehicle, state.mass_hat)
        target = desired(believed, options, gains, coordinates, y, ref, t)
        mass_rate = qabc.mass_hat_rate(
            options, gains, state.mass_hat, vehicle.mass, target.thrust / believed.mass, target.vel_err, x.quat
        )
        return target, {"psi_hat": qabc.psi_hat_rate(gains, target.vel_err), "mass_hat": mass_rate}

    return PositionLoop(init=init, step=step)


def cascade(outer: PositionLoop, inner: AttitudeLoop, state_type) -> Controller:
    """``Controller(init, step, loops)`` of ``outer`` cascaded into ``inner`` (the contract in the module
    docstring): the gains are ``(position, attitude)`` for the two loops, the state is the flat NamedTuple
    ``state_type`` of both loops' fields; ``loops`` gives the two apart (``base.Loops``: the outer
    loop's Target is what the inner loop holds)."""

    def init(gains):
        return state_type(**outer.init(gains.position), **inner.init(gains.attitude))

    def position(gains, state, x, ref, t):
        return outer.step(gains.position, state, x, ref, t, inner.coordinates)

    def attitude(gains, state, x, target: Target):
        torque, inner_rate, surface = inner.step(gains.attitude, state, x, target)
        quat_des, omega_des = inner.coordinates.diagnose(target.attitude, target.rate)
        diagnostics = Diagnostics(
            pos_des=target.pos_des, quat_des=quat_des, omega_des=omega_des, surface=surface, guard=target.guard
        )
        return Command(thrust=target.thrust, torque=torque), inner_rate, diagnostics

    def step(gains, state, x, ref, t):
        target, outer_rate = position(gains, state, x, ref, t)
        command, inner_rate, diagnostics = attitude(gains, state, x, target)
        return command, state_type(**outer_rate, **inner_rate), diagnostics

    return Controller(init=init, step=step, loops=Loops(outer=position, inner=attitude))
