"""Rotor model and mixer: rotor speeds ↔ total thrust and body torque, with prioritised saturation.

Rotor i sits at (x_i, y_i, 0) in {B} (FRD). Spinning at w_i [rad/s] it pushes f_i = k_f w_i² [N]
along −z_B, giving the moment (x_i, y_i, 0) × (0, 0, −f_i) = (−y_i f_i, x_i f_i, 0), and reacts on
the body with a drag torque spin_i k_m w_i² = spin_i (k_m/k_f) f_i about +z_B. Summed over rotors:

    u = (ℑ, τx, τy, τz) = A f,   A = [1 ; −y ; x ; spin k_m/k_f]   (rows; ``allocation``)

Motors are first order, ẇ = (w_c − w)/τ_m (``motor_rate``), and limited to w ∈ [w_min, w_max],
i.e. f_i ∈ [f_min, f_max] = [f(w_min), f(w_max)].

Terms a measured model may add (each left out of the program where it is not given, so that a model
without it computes what it did before it existed):

* thrust and drag-torque curves with a linear term, f = k_f w² + k_f,1 w and q = k_m w² + k_m,1 w
  (``thrust``, ``drag_torque``); the mixer then inverts the thrust curve exactly (``speed_for_thrust``)
  and allocates yaw with the quadratic terms' ratio k_m/k_f;
* a motor whose spin-up and spin-down differ, ẇ = a (w_c − w) + b (w_c² − w²) with (a, b) = ``rise``
  where w_c > w, else ``fall`` (in place of the time constant);
* the rotors' own inertia I_r about their axes: with the rotors' angular momentum along z_B,
  H = I_r Σ spin_i w_i, the body feels the gyroscopic torque (ω_y H, −ω_x H, 0) and the reaction to
  the rotors' spin-up (0, 0, I_r Σ spin_i ẇ_i) (``reaction_torque``);
* a linear drag of the airframe and rotors, f = −R diag(d) Rᵀ v in {I} (``drag_force``).

``mix`` inverts A (M = A⁻¹, columns m_0..m_3) one priority at a time, writing the rotor thrusts as
f = ℑ_c m_0 + β d_rp + α d_yaw with d_rp = m_1 τx + m_2 τy and d_yaw = m_3 τz:

1. ℑ_c = clip(ℑ, 4 f_min, 4 f_max): the thrust the rotors can give. m_0 = (¼, ¼, ¼, ¼) when
   Σx_i = Σy_i = Σspin_i = 0 (both layouts here), so every rotor then holds its share ℑ_c/4.
2. β = the largest value in [0, 1] for which some α ∈ [0, 1] keeps every rotor in [f_min, f_max]:
   roll/pitch is scaled as a vector (its direction is kept), and yaw may shrink to make room for it.
3. α = the largest value in [0, 1] that keeps every rotor in its limits given ℑ_c and β.

So yaw is given up first, then roll/pitch, thrust last, and wherever the full command is feasible
β = α = 1: the mixer inverts A exactly. (A β computed with the yaw removed would not: roll/pitch alone
can overdrive a rotor that the yaw brings back, and the result would jump at the feasible set's edge.)
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxquad.math import quaternion
from jaxquad.math.smooth import safe_sqrt
from jaxquad.math.vector import Vector3
from jaxquad.plant.dynamics import Command, PlantState

__all__ = [
    "Rotors",
    "actuation",
    "allocation",
    "drag_force",
    "drag_torque",
    "hover_speed",
    "mix",
    "motor_rate",
    "plus_layout",
    "reaction_torque",
    "speed_for_thrust",
    "thrust",
    "wrench",
    "x_layout",
]


class Rotors(NamedTuple):
    """Four rotors and their motors (a pytree of arrays).

    Attributes:
        arm_x, arm_y: (4,) rotor positions in {B} [m].
        spin: (4,) ±1, sign of each rotor's drag (reaction) torque on the body about +z_B [-];
            +1 for a rotor turning counter-clockwise seen from above.
        k_f: () thrust coefficient, f = k_f w² [N/(rad/s)²].
        k_m: () drag-torque coefficient, |τ| = k_m w² [N m/(rad/s)²].
        time_constant: () first-order motor time constant τ_m [s] (unused with ``rise`` and ``fall``).
        speed_min, speed_max: () rotor speed limits [rad/s].
        k_f_linear: optional () linear term of the thrust curve, f = k_f w² + k_f_linear w [N/(rad/s)].
        k_m_linear: optional () linear term of the drag-torque curve [N m/(rad/s)].
        rise, fall: optional (2,) each, the motor's (a [1/s], b [1/rad]) of
            ẇ = a (w_c − w) + b (w_c² − w²) while speeding up (w_c > w) and otherwise; both or neither.
        inertia: optional () inertia of one rotor (propeller and motor) about its axis [kg m²].
        drag: optional (3,) linear drag per body axis d, f = −R diag(d) Rᵀ v [N/(m/s)].

    None leaves a term out (module docstring).
    """

    arm_x: jnp.ndarray
    arm_y: jnp.ndarray
    spin: jnp.ndarray
    k_f: jnp.ndarray
    k_m: jnp.ndarray
    time_constant: jnp.ndarray
    speed_min: jnp.ndarray
    speed_max: jnp.ndarray
    k_f_linear: jnp.ndarray | None = None
    k_m_linear: jnp.ndarray | None = None
    rise: jnp.ndarray | None = None
    fall: jnp.ndarray | None = None
    inertia: jnp.ndarray | None = None
    drag: jnp.ndarray | None = None


def _rotors(arm_length, x_sign, y_sign, k_f, k_m, time_constant, speed_min, speed_max, dtype, terms):
    arm = jnp.asarray(arm_length, dtype)
    scalars = (jnp.asarray(v, dtype) for v in (k_f, k_m, time_constant, speed_min, speed_max))
    optional = {name: None if value is None else jnp.asarray(value, dtype) for name, value in terms.items()}
    return Rotors(
        arm * jnp.asarray(x_sign, dtype),
        arm * jnp.asarray(y_sign, dtype),
        jnp.asarray([1.0, -1.0, 1.0, -1.0], dtype),
        *scalars,
        **optional,
    )


def x_layout(arm_length, k_f, k_m, time_constant, speed_min, speed_max, dtype=jnp.float64, **terms) -> Rotors:
    """X quadrotor: rotors at ±45° from x_B, ``arm_length`` [m] from the centre.

    Order (clockwise seen from above): 0 front-right, 1 rear-right, 2 rear-left, 3 front-left.
    Spin (+1, −1, +1, −1): the diagonal pair 0, 2 turns counter-clockwise seen from above (drag
    torque about +z_B), the pair 1, 3 clockwise. Other arguments, and the optional ``terms``: the
    fields of ``Rotors``.
    """
    c = 0.5**0.5
    return _rotors(
        arm_length, [c, -c, -c, c], [c, c, -c, -c], k_f, k_m, time_constant, speed_min, speed_max, dtype, terms
    )


def plus_layout(arm_length, k_f, k_m, time_constant, speed_min, speed_max, dtype=jnp.float64, **terms) -> Rotors:
    """+ quadrotor: rotors on the body axes, ``arm_length`` [m] from the centre.

    Order: 0 front (+x_B), 1 right (+y_B), 2 rear, 3 left. Spin (+1, −1, +1, −1): front and rear
    turn counter-clockwise seen from above, right and left clockwise.
    """
    return _rotors(
        arm_length,
        [1.0, 0.0, -1.0, 0.0],
        [0.0, 1.0, 0.0, -1.0],
        *(k_f, k_m, time_constant, speed_min, speed_max, dtype, terms),
    )


def allocation(rotors: Rotors):
    """(4, 4) matrix A with (ℑ, τx, τy, τz) = A f for rotor thrusts f (4,) [N] (module docstring).

    Column i is rotor i's wrench per newton: thrust 1; moment (x_i, y_i, 0) × (0, 0, −1) = (−y_i, x_i, 0)
    [m]; drag torque spin_i k_m/k_f [m] about z_B.
    """
    ratio = rotors.k_m / rotors.k_f
    return jnp.stack([jnp.ones_like(rotors.arm_x), -rotors.arm_y, rotors.arm_x, rotors.spin * ratio])


def thrust(rotors: Rotors, speeds):
    """Rotor thrusts f = k_f w² (+ k_f_linear w) [N] of speeds w [rad/s], each of the shape of ``speeds``."""
    quadratic = rotors.k_f * speeds**2
    return quadratic if rotors.k_f_linear is None else quadratic + rotors.k_f_linear * speeds


def drag_torque(rotors: Rotors, speeds):
    """Rotor drag torques q = k_m w² (+ k_m_linear w) [N m] of speeds w [rad/s] (magnitudes; spin signs them)."""
    quadratic = rotors.k_m * speeds**2
    return quadratic if rotors.k_m_linear is None else quadratic + rotors.k_m_linear * speeds


def speed_for_thrust(rotors: Rotors, forces):
    """The speeds [rad/s] at which the rotors give ``forces`` [N] (the inverse of ``thrust`` for w ≥ 0):
    √(f/k_f), or (−k_f,1 + √(k_f,1² + 4 k_f f))/(2 k_f) with the linear term."""
    if rotors.k_f_linear is None:
        return safe_sqrt(forces / rotors.k_f)
    linear = rotors.k_f_linear
    return (safe_sqrt(linear**2 + 4.0 * rotors.k_f * forces) - linear) / (2.0 * rotors.k_f)


def wrench(rotors: Rotors, speeds) -> Command:
    """Total thrust [N] and body torque in {B} [N m] of rotor speeds ``speeds`` (4,) [rad/s].

    Without linear terms, A f (``allocation``); with them the yaw torque sums the drag-torque curve,
    Σ spin_i q(w_i), which A's ratio k_m/k_f gives only for the quadratic terms."""
    forces = thrust(rotors, speeds)
    u = allocation(rotors) @ forces
    yaw = u[3] if rotors.k_m_linear is None and rotors.k_f_linear is None else rotors.spin @ drag_torque(rotors, speeds)
    return Command(thrust=u[0], torque=Vector3(u[1], u[2], yaw))


def reaction_torque(rotors: Rotors, omega: Vector3, speeds, rates) -> Vector3:
    """Torque in {B} [N m] of the rotors' inertia (module docstring): (ω_y H, −ω_x H, I_r Σ spin_i ẇ_i)
    with H = I_r Σ spin_i w_i; ``omega`` Vector3 body rate [rad/s], ``speeds`` (4,) [rad/s] and their
    ``rates`` (4,) [rad/s²]. Needs ``rotors.inertia``."""
    momentum = rotors.inertia * (rotors.spin @ speeds)
    return Vector3(omega.y * momentum, -omega.x * momentum, rotors.inertia * (rotors.spin @ rates))


def drag_force(rotors: Rotors, quat_body, vel: Vector3) -> Vector3:
    """Linear drag −R diag(d) Rᵀ v in {I} [N] at attitude ``quat_body`` (body to inertial) and velocity
    ``vel`` in {I} [m/s]. Needs ``rotors.drag``."""
    d = rotors.drag
    if d is None:
        raise ValueError("drag_force: rotors.drag = None: expected the drag coefficients (3,) [N/(m/s)]")
    body = quaternion.rotate(quaternion.conjugate(quat_body), vel)
    return -quaternion.rotate(quat_body, Vector3(d[0] * body.x, d[1] * body.y, d[2] * body.z))


def _largest_scale(margin, rate, smoothing, valid=None):
    """Largest s ∈ [0, 1] with margin_j − s rate_j ≥ 0 for every valid j (margin ≥ 0), and whether s < 1.

    Hard: s = 1/max(1, max_j r_j), with the demand ratios r_j = max(rate_j, 0)/margin_j. Smooth (width
    w): s = 1/(w log(e^{1/w} + Σ_j e^{r_j/w})), a soft-max of (1, r) that is ≥ the hard max, so s stays
    ≤ the hard value (feasible) and > 0. A soft-min of the margin/rate ratios instead could fall below 0
    (by w log n) and reverse the torque.
    """
    # margin reaches 0 only up to rounding; the floor eps·rate keeps the ratio ≤ 1/eps there.
    pushing = rate > 0.0
    floored = jnp.maximum(margin, jnp.finfo(margin.dtype).eps * rate)
    demand = jnp.where(pushing, rate / jnp.where(pushing, floored, 1.0), 0.0)
    valid = jnp.ones(demand.shape, bool) if valid is None else valid
    if smoothing > 0.0:
        ratios = jnp.concatenate([jnp.ones(1, margin.dtype), demand.ravel()]) / smoothing
        inverse = smoothing * jax.nn.logsumexp(ratios, where=jnp.concatenate([jnp.ones(1, bool), valid.ravel()]))
    else:
        inverse = jnp.maximum(1.0, jnp.max(jnp.where(valid, demand, 0.0)))
    return 1.0 / inverse, jnp.any(valid & (demand > 1.0))


def _roll_pitch_scale(base, roll_pitch, yaw, smoothing):
    """β of step 2, for rotor thrusts normalised so that the limits are [0, 1].

    Every limit is a constraint q + β w + α v ≥ 0: 1 − base_i − β d_rp,i − α d_yaw,i (upper),
    base_i + β d_rp,i + α d_yaw,i (lower), α and 1 − α. Eliminating α (Fourier–Motzkin), some α exists
    iff for every pair with v_k ≥ 0 ≥ v_l: (−v_l)(q_k + β w_k) + v_k (q_l + β w_l) ≥ 0, i.e.
    margin_kl − β rate_kl ≥ 0, with margin ≥ 0 because β = α = 0 is feasible.
    """
    zero, one = jnp.zeros(1, base.dtype), jnp.ones(1, base.dtype)
    q = jnp.concatenate([1.0 - base, base, zero, one])
    w = jnp.concatenate([-roll_pitch, roll_pitch, zero, zero])
    v = jnp.concatenate([-yaw, yaw, one, -one])
    margin = -v[None, :] * q[:, None] + v[:, None] * q[None, :]
    rate = v[None, :] * w[:, None] - v[:, None] * w[None, :]
    return _largest_scale(margin, rate, smoothing, valid=(v[:, None] >= 0.0) & (v[None, :] <= 0.0))


def _yaw_scale(base, yaw, smoothing):
    """α of step 3 around the normalised base (limits [0, 1]): at most the largest feasible value, and
    at least the α that some rotors need to come back inside (those that roll/pitch pushed out)."""
    alpha, saturated = _largest_scale(jnp.where(yaw > 0.0, 1.0 - base, base), jnp.abs(yaw), smoothing)
    deficit = jnp.where(yaw > 0.0, -base, base - 1.0)
    moving = yaw != 0.0
    least = jnp.max(jnp.where(moving, deficit / jnp.where(moving, jnp.abs(yaw), 1.0), 0.0))
    return jnp.maximum(alpha, least), saturated


def mix(rotors: Rotors, command: Command, smoothing: float = 0.0):
    """Rotor speed command for a desired thrust and torque, saturated by priority (module docstring).

    With ``smoothing = w > 0`` (static, dimensionless) the hard operations become smooth, so gradients
    survive saturation (a clip has zero gradient beyond its limit):

    * thrust: the normalised t = (ℑ − 4 f_min)/(4 f_max − 4 f_min) is clamped by
      w softplus(t/w) − w softplus((t − 1)/w), which lies strictly inside (0, 1);
    * β, α: the soft-max form of ``_largest_scale``, never above the hard value (α is then raised to
      the least value the rotors need, a kink, not a flat).

    Every rotor stays within its limits. The bias: at a limit t is off by w log 2 and a scale is
    1/(1 + w log 2) instead of 1; inside, the errors decay like w e^{−gap/w}, with gap the distance of
    t from 0 and 1 and of each demand ratio from 1 (the 25 pair ratios of step 2 add up: keep w ≲ 0.1).

    Args:
        rotors: Rotors.
        command: Command, desired thrust ℑ () [N] along −z_B and torque Vector3 in {B} [N m].
        smoothing: static width w ≥ 0; 0 gives the hard mixer.

    Returns:
        ``(speeds, saturation)``: speeds (4,) [rad/s] in [w_min, w_max]; saturation () 1.0 where a
        limit acted (ℑ outside [4 f_min, 4 f_max], β < 1 or α < 1), else 0.0.
    """
    mixer = jnp.linalg.inv(allocation(rotors))
    f_min, f_max = thrust(rotors, rotors.speed_min), thrust(rotors, rotors.speed_max)
    span, low, high = f_max - f_min, 4.0 * f_min, 4.0 * f_max
    if smoothing > 0.0:
        t = (command.thrust - low) / (high - low)
        total = low + (high - low) * smoothing * (
            jax.nn.softplus(t / smoothing) - jax.nn.softplus((t - 1.0) / smoothing)
        )
    else:
        total = jnp.clip(command.thrust, low, high)
    # Rotor thrusts in units of the span, from f_min: rotor i is within its limits iff 0 ≤ f̃_i ≤ 1.
    base = (total * mixer[:, 0] - f_min) / span
    roll_pitch = (mixer[:, 1] * command.torque.x + mixer[:, 2] * command.torque.y) / span
    yaw = mixer[:, 3] * command.torque.z / span
    beta, roll_pitch_saturated = _roll_pitch_scale(base, roll_pitch, yaw, smoothing)
    base = base + beta * roll_pitch
    alpha, yaw_saturated = _yaw_scale(base, yaw, smoothing)
    forces = f_min + span * (base + alpha * yaw)
    saturated = (command.thrust < low) | (command.thrust > high) | roll_pitch_saturated | yaw_saturated
    return speed_for_thrust(rotors, forces), saturated.astype(total.dtype)


def motor_rate(rotors: Rotors, speeds, speeds_command):
    """ẇ (4,) [rad/s²] for speeds w and commanded speeds w_c, each (4,) [rad/s]: (w_c − w)/τ_m, or with
    ``rise`` and ``fall`` a (w_c − w) + b (w_c² − w²), (a, b) by whether w_c > w (module docstring)."""
    rise, fall = rotors.rise, rotors.fall
    if rise is None or fall is None:
        if rise is not None or fall is not None:
            raise ValueError("motor_rate: expected both Rotors.rise and Rotors.fall, or neither")
        return (speeds_command - speeds) / rotors.time_constant
    gap, squares = speeds_command - speeds, speeds_command**2 - speeds**2
    return jnp.where(speeds_command > speeds, rise[0] * gap + rise[1] * squares, fall[0] * gap + fall[1] * squares)


def hover_speed(rotors: Rotors, mass, gravity):
    """Rotor speed [rad/s] at which four equal rotors hold m g (``speed_for_thrust`` of m g/4; √(m g/(4 k_f))
    without a linear term); mass [kg], g [m/s²]."""
    if rotors.k_f_linear is None:
        return jnp.sqrt(mass * gravity / (4.0 * rotors.k_f))
    return speed_for_thrust(rotors, mass * gravity / 4.0)


def actuation(rotors: Rotors, x: PlantState, speeds_command):
    """What the rotors apply at state ``x`` under speed commands ``speeds_command`` (4,) [rad/s]: the
    Command of their speeds (``wrench``, with ``reaction_torque`` where they have an inertia) and the
    speeds' rate (4,) [rad/s²] (``motor_rate``)."""
    rate = motor_rate(rotors, x.rotor_speed, speeds_command)
    applied = wrench(rotors, x.rotor_speed)
    if rotors.inertia is not None:
        applied = applied._replace(torque=applied.torque + reaction_torque(rotors, x.omega, x.rotor_speed, rate))
    return applied, rate
