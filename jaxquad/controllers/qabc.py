"""QABC: quaternion adaptive backstepping position control (outer loop; D5, D10–D12).

Element-wise per axis, with Θ = diag θ and Ψ̂ = diag ψ̂:

    p̃ = p − p_d,   v_d = −Θ p̃ + ṗ_d,   ṽ = v − v_d                       (eq9, eq13, eq15)
    F = (Θ² − I) p̃ − (Θ + Ψ̂) ṽ + p̈_d                                   (D5; eq19 as printed:
                                                                          F = Θ² p̃ − Ψ̂ ṽ + p̈_d)
    ψ̂̇ = η ∘ ṽ²                                                           (eqad1p)

The virtual acceleration F becomes a thrust and a desired attitude (D10, D11):

    ℑ = m0 ‖g e3 − F‖,  q0d = √(½ + m0 (g − Fz)/(2ℑ)),  q1d = m0 Fy/(2ℑ q0d),  q2d = −m0 Fx/(2ℑ q0d)

so that ``g e3 − (ℑ/m0) R(Q_d) e3 = F`` exactly. Singularity guard (D12): before the map, Fz
is capped at g − δ and the commanded tilt at ``max_tilt``, so ℑ ≥ m0 δ > 0 and q0d ≥ cos(max_tilt/2).
``"hard"`` (the default) clips, so ω_d and ω̇_d jump where the guard engages; ``"smooth"`` caps both
with ``smooth.soft_cap`` over a band of ``guard_width``, so that F, and with it Q_d, ω_d and ω̇_d, stay
continuous (what tuning flies, ``tune.guard``). Its price is a curvature term ``Ḟ² soft_cap''`` in
F̈, hence in ω̇_d and the torque, that grows as Ḟ²/width when F crosses the band fast.

Mass adaptation (not in the paper; docs/equations.md, "The adaptation laws", D31), with γm = 0 the paper's law:

    m̂̇ = γm ‖g e3 − F‖ ṽᵀ R(Q) e3,   m̂ ∈ [½ m0, 2 m0] (projection),   ℑ = m̂ ‖g e3 − F‖

With V_m = (m − m̂)²/(2 γm m), V̇_m cancels the thrust error's term ṽᵀ (1 − m̂/m) ‖g e3 − F‖ R e3 in
the velocity-error dynamics. The attitude command does not depend on m̂, only the thrust does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax.numpy as jnp

from jaxquad.controllers import feedforward as feedforward_methods
from jaxquad.math import quaternion as quat
from jaxquad.math.quaternion import Quaternion
from jaxquad.math.smooth import safe_sqrt, soft_cap
from jaxquad.math.vector import Vector3, dot
from jaxquad.plant.dynamics import translational_acceleration

__all__ = [
    "ATTITUDE_COMMANDS",
    "GUARDS",
    "OUTER_LAWS",
    "THRUST_SIGNS",
    "GuardOptions",
    "PositionGains",
    "PositionOptions",
    "attitude_command",
    "believed_vehicle",
    "limit_virtual_control",
    "mass_hat_rate",
    "nominal_field",
    "nominal_rates",
    "psi_hat_rate",
    "virtual_control",
    "virtual_control_at",
]

OUTER_LAWS = ("backstepping", "paper")
GUARDS = ("hard", "smooth")
# σ of the thrust axis u = g e3 − σ F per attitude command: corrected (D10, D11) 1, eq23/24 as printed −1
THRUST_SIGNS = {"corrected": 1.0, "paper": -1.0}
ATTITUDE_COMMANDS = tuple(THRUST_SIGNS)


class PositionGains(NamedTuple):
    """Gains of the position loop, Vector3s over the inertial axes.

    Their scenario keys, units, defaults and ranges are declared once, in ``qabc_gains.POSITION``.

    Attributes:
        theta: backstepping gains θ [1/s].
        eta: adaptation rates η of ψ̂ [1/m²] (ψ̂̇ = η ṽ² in 1/s², ṽ in m/s).
        psi_hat0: initial adaptive gain ψ̂(0) [1/s].
        gamma_m: () mass adaptation rate γm [kg s²/m²] (0: none, the paper's law; D31).
    """

    theta: Vector3
    eta: Vector3
    psi_hat0: Vector3
    gamma_m: jnp.ndarray


@dataclass(frozen=True)
class GuardOptions:
    """Static options of the singularity guard ``limit_virtual_control``, for the laws that take only
    it (SE(3), PID): ``max_tilt`` [rad], ``vertical_margin`` δ [m/s²], ``guard`` (one of ``GUARDS``)
    and ``guard_width``, the smooth guard's band [m/s²]."""

    max_tilt: float = 1.3962634015954636  # 80 deg
    vertical_margin: float = 0.5
    guard: str = "hard"
    guard_width: float = 5.0  # narrower bands give Ḟ²/width spikes in ω̇_d (docs/tuning.md)


@dataclass(frozen=True)
class PositionOptions:
    """Static options of the position loop.

    Attributes:
        law: ``"backstepping"`` (exact, D5) or ``"paper"`` (eq19 as printed).
        attitude_command: ``"corrected"`` (D10, D11) or ``"paper"`` (eq23/24 as printed).
        max_tilt: largest commanded tilt of −z_B from −e3 [rad].
        vertical_margin: δ, F_z is kept below g − δ [m/s²].
        guard: one of ``GUARDS``: ``"hard"`` (clipped) or ``"smooth"`` (C², over a band of ``guard_width``).
        guard_width: the smooth guard's band [m/s²]: F_z from g − δ − width, ‖F_xy‖ from its bound − width.
        feedforward: how the cascade takes the derivatives of its command, one of
            ``feedforward.METHODS``: ``"staged"`` (stage by stage) or ``"nested_jvp"`` (the oracle).
        adapt_mass: whether the thrust uses the mass estimate m̂ (module docstring, D31); off, m̂ stays
            m0 and the loop is the paper's, bit for bit.
    """

    law: str = "backstepping"
    attitude_command: str = "corrected"
    max_tilt: float = GuardOptions.max_tilt
    vertical_margin: float = GuardOptions.vertical_margin
    guard: str = GuardOptions.guard
    guard_width: float = GuardOptions.guard_width
    feedforward: str = "staged"
    adapt_mass: bool = False

    def __post_init__(self):
        if self.feedforward not in feedforward_methods.METHODS:
            accepted = ", ".join(feedforward_methods.METHODS)
            raise ValueError(f"feedforward = {self.feedforward!r}: accepted values are {accepted}")


def virtual_control(gains: PositionGains, psi_hat, pos_err, vel, ref_vel, ref_acc, law):
    """Virtual acceleration F [m/s²] and velocity error ṽ [m/s], Vector3s in {I} (module docstring).

    Args:
        gains: PositionGains.
        psi_hat: Vector3, adaptive gain ψ̂ [1/s].
        pos_err: Vector3, p − p_d [m].
        vel: Vector3, v [m/s].
        ref_vel: Vector3, ṗ_d [m/s].
        ref_acc: Vector3, p̈_d [m/s²].
        law: one of ``OUTER_LAWS`` (static).
    """
    theta = gains.theta
    vel_err = vel - (-theta * pos_err + ref_vel)
    if law == "backstepping":
        accel = (theta * theta - 1.0) * pos_err - (theta + psi_hat) * vel_err + ref_acc
    elif law == "paper":
        accel = theta * theta * pos_err - psi_hat * vel_err + ref_acc
    else:
        raise ValueError(f"law = {law!r}: accepted values are {', '.join(OUTER_LAWS)}")
    return accel, vel_err


def virtual_control_at(gains: PositionGains, law, y, motion):
    """``virtual_control`` at the controller's view ``y = (p, v, ψ̂, Q, ω)`` and the reference motion
    ``motion`` (p_d, ṗ_d, p̈_d: Vector3s ``pos``, ``vel``, ``acc`` in {I}); ``law`` one of ``OUTER_LAWS``."""
    pos, vel, psi_hat, _, _ = y
    return virtual_control(gains, psi_hat, pos - motion.pos, vel, motion.vel, motion.acc, law)


def limit_virtual_control(accel, gravity, options):
    """Singularity guard (D12): ``F_z ≤ g − δ`` and tilt ``atan(‖F_xy‖/(g − F_z)) ≤ max_tilt``.

    ``options`` (GuardOptions or PositionOptions; static) gives ``max_tilt``, ``vertical_margin`` δ and
    ``guard``: ``"hard"`` clips F_z and scales F_xy onto the bound, ``"smooth"`` applies
    ``smooth.soft_cap`` with ``guard_width`` to F_z and to ‖F_xy‖ (F unchanged outside the bands).
    Returns the limited F (Vector3) [m/s²] and a flag () that is 1.0 where either limit acted.
    """
    if options.guard not in GUARDS:
        raise ValueError(f"guard = {options.guard!r}: accepted values are {', '.join(GUARDS)}")
    ceiling = gravity - options.vertical_margin
    smooth = options.guard == "smooth"
    width = options.guard_width if smooth else 0.0
    vertical = soft_cap(accel.z, ceiling, width) if smooth else jnp.minimum(accel.z, ceiling)
    horizontal_norm = safe_sqrt(accel.x * accel.x + accel.y * accel.y)
    allowed = jnp.tan(options.max_tilt) * (gravity - vertical)
    tilted = horizontal_norm > jnp.maximum(allowed - width, 0.0)  # never at ‖F_xy‖ = 0
    safe_norm = jnp.where(tilted, horizontal_norm, 1.0)
    capped = soft_cap(safe_norm, allowed, width) if smooth else allowed
    scale = jnp.where(tilted, capped / safe_norm, 1.0)
    limited = Vector3(accel.x * scale, accel.y * scale, vertical)
    active = jnp.logical_or(tilted, accel.z > ceiling - width).astype(vertical.dtype)
    return limited, active


def attitude_command(accel, mass, gravity, kind):
    """Thrust ℑ () [N] and yaw-free desired attitude Q_d (Quaternion) from F (Vector3) [m/s²] (module docstring).

    Q_d is the shortest rotation taking e3 to ``b = (g e3 − F)/‖g e3 − F‖``, written as
    ``normalize([1 + e3·b, e3 × b]) = normalize([s + (g − F_z), F_y, −F_x, 0])`` with ``s = ℑ/m0``;
    this equals the q0d, q1d, q2d of the module docstring and needs a single square root.

    ``kind="paper"`` uses eq23/24 as printed: ``(F_z + g)`` and the signs of q1d, q2d of a z-up
    model, which with this NED plant gives positive feedback (the loop diverges).
    """
    fx, fy, fz = accel
    if kind not in THRUST_SIGNS:
        raise ValueError(f"attitude_command = {kind!r}: accepted values are {', '.join(ATTITUDE_COMMANDS)}")
    sign = THRUST_SIGNS[kind]
    vertical = gravity - sign * fz
    specific = safe_sqrt(fx * fx + fy * fy + vertical * vertical)  # ℑ/m0 [m/s²]
    unnormalized = Quaternion(specific + vertical, sign * fy, -sign * fx, jnp.zeros_like(fx))
    return mass * specific, quat.normalize(unnormalized)


def nominal_field(outer, vehicle, gains: PositionGains, omega_dot=None):
    """The controller's nominal closed-loop field on ``y = (p, v, ψ̂, Q, ω)`` (docs/equations.md, "Desired rates"):

        ṗ = v,   v̇ = g e3 − (ℑ/m0) R(Q) e3,   ψ̂̇ = η ∘ ṽ²,   Q̇ = ½ Q ⊗ [0, ω],   ω̇ = 0

    for an outer loop ``outer(y, t) -> (command, (ℑ, ṽ, ...))`` built on this position loop; returns
    ``field(y, t) -> ẏ``. ``omega_dot`` replaces the ω̇ entry (no command of the outer loop depends on it).
    """

    def field(y, t):
        _, (thrust, vel_err, *_) = outer(y, t)
        return nominal_rates(vehicle, gains, y, thrust, vel_err, omega_dot)

    return field


def nominal_rates(vehicle, gains: PositionGains, y, thrust, vel_err, omega_dot=None):
    """``ẏ`` of ``nominal_field`` at ``y = (p, v, ψ̂, Q, ω)`` for the thrust ℑ () [N] and velocity error ṽ
    (Vector3, {I}) [m/s] that the position loop made there."""
    _, vel, _, q, omega = y
    accel = translational_acceleration(q, thrust, vehicle.mass, vehicle.gravity)  # the plant's, with m0
    rate = omega.map(jnp.zeros_like) if omega_dot is None else omega_dot
    return (vel, accel, psi_hat_rate(gains, vel_err), quat.kinematics(q, omega), rate)


MASS_RANGE = (0.5, 2.0)  # the projection's bounds on m̂, as multiples of m0


def _mass_bounds(nominal_mass):
    """``MASS_RANGE`` · m0 [kg]: the projection's bounds on m̂."""
    return MASS_RANGE[0] * nominal_mass, MASS_RANGE[1] * nominal_mass


def believed_vehicle(options: PositionOptions, vehicle, mass_hat):
    """The Vehicle the position loop makes its thrust for: m0 replaced by m̂ () [kg], clipped to
    ``MASS_RANGE`` · m0 (an RK4 stage may overstep the bound by O(dt)), where ``options.adapt_mass``;
    else ``vehicle`` itself."""
    if not options.adapt_mass:
        return vehicle
    low, high = _mass_bounds(vehicle.mass)
    return vehicle._replace(mass=jnp.clip(mass_hat, low, high))


def mass_hat_rate(options: PositionOptions, gains: PositionGains, mass_hat, nominal_mass, specific_thrust, vel_err, q):
    """Mass adaptation (module docstring, D31): ``m̂̇ = γm ‖g e3 − F‖ ṽᵀ R(Q) e3`` [kg/s], zero where m̂ is
    at a bound of ``MASS_RANGE`` · m0 and the rate points outward, and zero without ``options.adapt_mass``.

    Args:
        options: PositionOptions (``adapt_mass``, static); gains: PositionGains (``gamma_m``).
        mass_hat: () m̂ [kg]; nominal_mass: () m0 [kg].
        specific_thrust: () ‖g e3 − F‖ = ℑ/m̂ [m/s²], F after the guard.
        vel_err: Vector3 ṽ in {I} [m/s]; q: Quaternion Q (body to inertial).
    """
    if not options.adapt_mass:
        return jnp.zeros_like(mass_hat)
    down = quat.thrust_direction(q)  # R(Q) e3 in {I}
    rate = gains.gamma_m * specific_thrust * dot(vel_err, down)
    low, high = _mass_bounds(nominal_mass)
    outward = jnp.logical_or(
        jnp.logical_and(mass_hat >= high, rate > 0.0), jnp.logical_and(mass_hat <= low, rate < 0.0)
    )
    return jnp.where(outward, jnp.zeros_like(rate), rate)


def psi_hat_rate(gains: PositionGains, vel_err):
    """Adaptation law ``ψ̂̇ = η ∘ ṽ²`` (eqad1p); Vector3 [1/s²]."""
    return gains.eta * vel_err * vel_err
