"""Rotor model and mixer: rotor speeds ↔ total thrust and body torque, with prioritised saturation.

Rotor i sits at (x_i, y_i, 0) in {B} (FRD). Spinning at w_i [rad/s] it pushes f_i = k_f w_i² [N]
along −z_B, giving the moment (x_i, y_i, 0) × (0, 0, −f_i) = (−y_i f_i, x_i f_i, 0), and reacts on
the body with a drag torque spin_i k_m w_i² = spin_i (k_m/k_f) f_i about +z_B. Summed over rotors:

    u = (ℑ, τx, τy, τz) = A f,   A = [1 ; −y ; x ; spin k_m/k_f]   (rows; ``allocation``)

Motors are first order, ẇ = (w_c − w)/τ_m (``motor_rate``), and limited to w ∈ [w_min, w_max],
i.e. f_i ∈ [f_min, f_max] = k_f [w_min², w_max²].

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

from jaxquad.math.smooth import safe_sqrt
from jaxquad.math.vector import Vector3
from jaxquad.plant.dynamics import Command

__all__ = ["Rotors", "allocation", "hover_speed", "mix", "motor_rate", "plus_layout", "wrench", "x_layout"]


class Rotors(NamedTuple):
    """Four rotors and their motors (a pytree of arrays).

    Attributes:
        arm_x, arm_y: (4,) rotor positions in {B} [m].
        spin: (4,) ±1, sign of each rotor's drag (reaction) torque on the body about +z_B [-];
            +1 for a rotor turning counter-clockwise seen from above.
        k_f: () thrust coefficient, f = k_f w² [N/(rad/s)²].
        k_m: () drag-torque coefficient, |τ| = k_m w² [N m/(rad/s)²].
        time_constant: () first-order motor time constant τ_m [s].
        speed_min, speed_max: () rotor speed limits [rad/s].
    """

    arm_x: jnp.ndarray
    arm_y: jnp.ndarray
    spin: jnp.ndarray
    k_f: jnp.ndarray
    k_m: jnp.ndarray
    time_constant: jnp.ndarray
    speed_min: jnp.ndarray
    speed_max: jnp.ndarray


def _rotors(arm_length, x_sign, y_sign, k_f, k_m, time_constant, speed_min, speed_max, dtype):
    arm = jnp.asarray(arm_length, dtype)
    scalars = (jnp.asarray(v, dtype) for v in (k_f, k_m, time_constant, speed_min, speed_max))
    return Rotors(
        arm * jnp.asarray(x_sign, dtype),
        arm * jnp.asarray(y_sign, dtype),
        jnp.asarray([1.0, -1.0, 1.0, -1.0], dtype),
        *scalars,
    )


def x_layout(arm_length, k_f, k_m, time_constant, speed_min, speed_max, dtype=jnp.float64) -> Rotors:
    """X quadrotor: rotors at ±45° from x_B, ``arm_length`` [m] from the centre.

    Order (clockwise seen from above): 0 front-right, 1 rear-right, 2 rear-left, 3 front-left.
    Spin (+1, −1, +1, −1): the diagonal pair 0, 2 turns counter-clockwise seen from above (drag
    torque about +z_B), the pair 1, 3 clockwise. Other arguments: the fields of ``Rotors``.
    """
    c = 0.5**0.5
    return _rotors(arm_length, [c, -c, -c, c], [c, c, -c, -c], k_f, k_m, time_constant, speed_min, speed_max, dtype)


def plus_layout(arm_length, k_f, k_m, time_constant, speed_min, speed_max, dtype=jnp.float64) -> Rotors:
    """+ quadrotor: rotors on the body axes, ``arm_length`` [m] from the centre.

    Order: 0 front (+x_B), 1 right (+y_B), 2 rear, 3 left. Spin (+1, −1, +1, −1): front and rear
    turn counter-clockwise seen from above, right and left clockwise.
    """
    return _rotors(
        arm_length, [1.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, -1.0], k_f, k_m, time_constant, speed_min, speed_max, dtype
    )


def allocation(rotors: Rotors):
    """(4, 4) matrix A with (ℑ, τx, τy, τz) = A f for rotor thrusts f (4,) [N] (module docstring).

    Column i is rotor i's wrench per newton: thrust 1; moment (x_i, y_i, 0) × (0, 0, −1) = (−y_i, x_i, 0)
    [m]; drag torque spin_i k_m/k_f [m] about z_B.
    """
    ratio = rotors.k_m / rotors.k_f
    return jnp.stack([jnp.ones_like(rotors.arm_x), -rotors.arm_y, rotors.arm_x, rotors.spin * ratio])


def wrench(rotors: Rotors, speeds) -> Command:
    """Total thrust [N] and body torque in {B} [N m] of rotor speeds ``speeds`` (4,) [rad/s]."""
    u = allocation(rotors) @ (rotors.k_f * speeds**2)
    return Command(thrust=u[0], torque=Vector3(u[1], u[2], u[3]))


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
    f_min, f_max = rotors.k_f * rotors.speed_min**2, rotors.k_f * rotors.speed_max**2
    span, low, high = f_max - f_min, 4.0 * f_min, 4.0 * f_max
    if smoothing > 0.0:
        t = (command.thrust - low) / (high - low)
        thrust = low + (high - low) * smoothing * (
            jax.nn.softplus(t / smoothing) - jax.nn.softplus((t - 1.0) / smoothing)
        )
    else:
        thrust = jnp.clip(command.thrust, low, high)
    # Rotor thrusts in units of the span, from f_min: rotor i is within its limits iff 0 ≤ f̃_i ≤ 1.
    base = (thrust * mixer[:, 0] - f_min) / span
    roll_pitch = (mixer[:, 1] * command.torque.x + mixer[:, 2] * command.torque.y) / span
    yaw = mixer[:, 3] * command.torque.z / span
    beta, roll_pitch_saturated = _roll_pitch_scale(base, roll_pitch, yaw, smoothing)
    base = base + beta * roll_pitch
    alpha, yaw_saturated = _yaw_scale(base, yaw, smoothing)
    forces = f_min + span * (base + alpha * yaw)
    saturated = (command.thrust < low) | (command.thrust > high) | roll_pitch_saturated | yaw_saturated
    return safe_sqrt(forces / rotors.k_f), saturated.astype(thrust.dtype)


def motor_rate(rotors: Rotors, speeds, speeds_command):
    """ẇ = (w_c − w)/τ_m (4,) [rad/s²] for speeds w and commanded speeds w_c, each (4,) [rad/s]."""
    return (speeds_command - speeds) / rotors.time_constant


def hover_speed(rotors: Rotors, mass, gravity):
    """Rotor speed [rad/s] at which four equal rotors hold m g: √(m g / (4 k_f)); mass [kg], g [m/s²]."""
    return jnp.sqrt(mass * gravity / (4.0 * rotors.k_f))
