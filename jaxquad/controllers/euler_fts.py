"""Euler-angle baseline: QABC position control cascaded into an adaptive fast-terminal sliding-mode
attitude law in ZYX Euler angles (``jaxquad.math.euler``), in the style of Labbadi & Cherkaoui, "Robust
adaptive backstepping fast terminal sliding mode controller for uncertain quadrotor UAV", Aerospace
Science and Technology 93 (2019), the design the paper's Fig. 7 compares against.

Position loop, exactly QABC's (``qabc``): F limited by the guard, ℑ = m0 ‖g e3 − F‖, ψ̂̇ = η ∘ ṽ².
Desired roll and pitch from b = (g e3 − F)/‖g e3 − F‖ = R(η_d) e3 and the desired yaw ψ_d:

    b' = Rz(−ψ_d) b = (cφ sθ, −sφ, cφ cθ),   φ_d = asin(−b'_y) = atan2(−b'_y, √(b'_x² + b'_z²)),
    θ_d = atan2(b'_x, b'_z)

η_d, η̇_d, η̈_d are exact, along the nominal field of ``outer_loop`` by the method of
``PositionOptions.feedforward`` (``feedforward.staged`` or ``feedforward.along``); the law
is ``outer_loop.cascade`` of QABC's position loop into the attitude loop below (``EULER``). The guard keeps
b'_z > 0, so |θ_d| < π/2: the desired pitch never reaches the singularity, the measured one can.

Attitude loop, element-wise, with η = from_quaternion(Q), sig(e)^γ and its derivative ϱ'(e) from
``smooth.fractional_power`` (C¹ patch inside |e| ≤ ε) and sw = ``smooth.switch``:

    e = wrap(η − η_d),   ė = W(η) ω − η̇_d,   s = ė + α ∘ e + β ∘ sig(e)^γ
    a = η̈_d − α ∘ ė − β ∘ (ϱ'(e) ∘ ė) − k_s ∘ s − k̂ ∘ sw(s)
    τ = J0 W⁻¹(η) (a − Ẇ ω) − (J0 ω) × ω,   Ẇ ω = jvp(η ↦ W(η) ω, η̇ = W(η) ω)
    k̂̇ = ρ ∘ |s|

On the nominal plant (η̈ = Ẇ ω + W ω̇, J0 ω̇ = (J0 ω) × ω + τ) this gives ṡ = −k_s ∘ s − k̂ ∘ sw(s).
W and Ẇ hold tan θ and 1/cos θ, deliberately unguarded (the kinematic singularity of Euler designs):
near θ = ±π/2 the torque grows without bound, where cos θ = 0 it is not finite, and the rollout flags
either as a divergence. When the measured pitch passes ±π/2, φ and ψ jump by π, and so does e.

Where this may differ from Labbadi & Cherkaoui (2019), which this law follows in structure, not line
by line: their position loop is a backstepping FTSMC of its own, here it is QABC's, so that a
comparison isolates the attitude representation; the placement of the gains, the adaptation law,
the C¹ patch of sig^γ inside ε, the boundary-layer switching surrogate and the wrapped angle error
are this module's choices.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, NamedTuple

import jax
import jax.numpy as jnp

from jaxquad.controllers import outer_loop, qabc
from jaxquad.controllers.base import Controller
from jaxquad.math import euler
from jaxquad.math.smooth import fractional_power, safe_sqrt, switch
from jaxquad.math.vector import Vector3, cross

__all__ = [
    "EULER",
    "EulerAttitudeGains",
    "EulerFTSGains",
    "EulerFTSOptions",
    "EulerFTSState",
    "attitude_loop",
    "attitude_torque",
    "desired_euler",
    "euler_fts",
]


class EulerAttitudeGains(NamedTuple):
    """Gains of the Euler attitude loop; Vector3s over (φ, θ, ψ) and scalars.

    Their scenario keys, units, defaults and ranges are declared once, in ``euler_fts_gains.EULER``.

    Attributes:
        alpha: α, linear weight of e in s [1/s].
        beta: β, weight of sig(e)^γ in s [rad^(1−γ)/s].
        gamma: () γ in (0, 1), the fractional power [-].
        k_s: linear reaching gain [1/s].
        rho: ρ, adaptation rate of k̂, k̂̇ = ρ ∘ |s| [1/s²].
        k_hat0: initial switching gain k̂(0) [rad/s²].
        width: () boundary-layer width of sw [rad/s].
        threshold: () ε of the fractional power [rad].
    """

    alpha: Vector3
    beta: Vector3
    gamma: jnp.ndarray
    k_s: Vector3
    rho: Vector3
    k_hat0: Vector3
    width: jnp.ndarray
    threshold: jnp.ndarray


class EulerFTSGains(NamedTuple):
    """``position`` (qabc.PositionGains) and ``attitude`` (EulerAttitudeGains)."""

    position: qabc.PositionGains
    attitude: EulerAttitudeGains


class EulerFTSState(NamedTuple):
    """Adaptive estimates: ``psi_hat`` ψ̂ [1/s] and ``k_hat`` k̂ [rad/s²] (Vector3s), ``mass_hat`` m̂ () [kg]
    (``qabc.mass_hat_rate``; m0 throughout when γm = 0)."""

    psi_hat: Annotated[Vector3, "1/s"]
    k_hat: Annotated[Vector3, "rad/s^2"]
    mass_hat: Annotated[jnp.ndarray, "kg"]


@dataclass(frozen=True)
class EulerFTSOptions:
    """``position`` (qabc.PositionOptions) and ``switching`` (a ``smooth.SWITCHING_KINDS`` entry)."""

    position: qabc.PositionOptions = field(default_factory=qabc.PositionOptions)
    switching: str = "boundary_layer"


def _angles(vehicle, accel, yaw) -> Vector3:
    """η_d (Vector3) [rad] of F after the guard (Vector3, {I}) [m/s²] and ψ_d () [rad] (module docstring)."""
    up = Vector3(-accel.x, -accel.y, vehicle.gravity - accel.z)  # g e3 − F = (ℑ/m0) b
    cy, sy = jnp.cos(yaw), jnp.sin(yaw)
    bx, by = cy * up.x + sy * up.y, cy * up.y - sy * up.x  # Rz(−ψ_d)(g e3 − F); b'_z = g − F_z ≥ δ
    return Vector3(jnp.arctan2(-by, safe_sqrt(bx * bx + up.z * up.z)), jnp.arctan2(bx, up.z), yaw)


def _diagnose(eta_des, eta_des_dot):
    """``(Q_d, ω_d)`` of η_d [rad] and η̇_d [rad/s] for Diagnostics."""
    return euler.to_quaternion(eta_des), euler.body_rates(eta_des, eta_des_dot)


EULER = outer_loop.Coordinates(
    attitude=lambda vehicle, q_des, accel, yaw: _angles(vehicle, accel, yaw),  # Q_d unused
    diagnose=_diagnose,
    attitude_command="corrected",  # η_d is of b = (g e3 − F)/‖g e3 − F‖, whatever the quaternion map
)


def desired_euler(vehicle, options: EulerFTSOptions, gains: EulerFTSGains, y, ref, t):
    """``(η_d, η̇_d, η̈_d, (ℑ, ṽ, p_d, guard))`` at ``y = (p, v, ψ̂, Q, ω)`` (``outer_loop.desired``).

    Args:
        vehicle: the nominal Vehicle (m0, g).
        options: EulerFTSOptions (static).
        gains: EulerFTSGains.
        y: tuple (p [m], v [m/s], ψ̂ [1/s] (Vector3s in {I}), Q (Quaternion), ω [rad/s] (Vector3, {B})).
        ref: trajectories.Reference.
        t: () time [s].

    Returns:
        Vector3s η_d [rad], η̇_d [rad/s], η̈_d [rad/s²]; thrust () [N], ṽ [m/s], p_d [m], guard () flag.
    """
    target = outer_loop.desired(vehicle, options.position, gains.position, EULER, y, ref, t)
    return target.attitude, target.rate, target.rate_dot, (target.thrust, target.vel_err, target.pos_des, target.guard)


def attitude_torque(gains: EulerAttitudeGains, switching, inertia, k_hat, q, omega, eta_des, eta_des_dot, eta_des_ddot):
    """Body torque of the Euler FTSMC law (module docstring).

    Args:
        gains: EulerAttitudeGains.
        switching: one of ``smooth.SWITCHING_KINDS`` (static).
        inertia: Vector3, nominal diag J0 in {B} [kg m²].
        k_hat: Vector3, adaptive switching gain k̂ [rad/s²].
        q: Quaternion Q (body to inertial); omega: Vector3 ω in {B} [rad/s].
        eta_des, eta_des_dot, eta_des_ddot: Vector3s η_d [rad], η̇_d [rad/s], η̈_d [rad/s²].

    Returns:
        torque (Vector3, {B}) [N m], k̂̇ (Vector3) [rad/s³], s (Vector3) [rad/s].
    """
    eta = euler.from_quaternion(q)
    rates = lambda angles: euler.euler_rates(angles, omega)
    eta_dot = rates(eta)
    _, w_dot_omega = jax.jvp(rates, (eta,), (eta_dot,))  # Ẇ ω
    err = (eta - eta_des).map(euler.wrap)
    err_dot = eta_dot - eta_des_dot
    pairs = [fractional_power(e, gains.gamma, gains.threshold) for e in err]
    sig, slope = (Vector3(*column) for column in zip(*pairs))
    surface = err_dot + gains.alpha * err + gains.beta * sig
    reaching = gains.k_s * surface + k_hat * surface.map(lambda s: switch(s, switching, gains.width))
    accel = eta_des_ddot - gains.alpha * err_dot - gains.beta * (slope * err_dot) - reaching
    omega_dot = euler.body_rates(eta, accel - w_dot_omega)
    torque = inertia * omega_dot - cross(inertia * omega, omega)
    return torque, gains.rho * surface.map(jnp.abs), surface


def attitude_loop(vehicle, switching: str) -> outer_loop.AttitudeLoop:
    """The Euler FTSMC (``attitude_torque``) for the nominal J0 of ``vehicle`` as an inner loop, with the
    switching law ``switching`` (static); its field is ``k_hat`` k̂, its surface s."""

    def init(gains: EulerAttitudeGains) -> dict:
        return {"k_hat": gains.k_hat0}

    def step(gains: EulerAttitudeGains, state, x, target: outer_loop.Target):
        torque, k_hat_rate, surface = attitude_torque(
            gains,
            switching,
            vehicle.inertia,
            state.k_hat,
            x.quat,
            x.omega,
            target.attitude,
            target.rate,
            target.rate_dot,
        )
        return torque, {"k_hat": k_hat_rate}, surface

    return outer_loop.AttitudeLoop(init=init, step=step, coordinates=EULER)


def euler_fts(vehicle, options: EulerFTSOptions = EulerFTSOptions()) -> Controller:
    """``Controller(init, step)``: QABC + Euler FTSMC for the nominal ``vehicle`` (m0, J0, g), the
    ``outer_loop.cascade`` of ``outer_loop.position_loop`` into ``attitude_loop``; the state is
    EulerFTSState (ψ̂, k̂, m̂); the thrust uses the mass estimate m̂ as the cascade does."""
    outer = outer_loop.position_loop(vehicle, options.position)
    return outer_loop.cascade(outer, attitude_loop(vehicle, options.switching), EulerFTSState)
