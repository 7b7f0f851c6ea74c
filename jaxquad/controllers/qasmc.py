"""QASMC: quaternion adaptive non-singular sliding-mode attitude control (inner loop; D13–D22, D28, D29).

Corrected law (D13–D22 in docs/paper-deviations.md), element-wise with c = c1/c2:

    Q̃ = Q_d* ⊗ Q  (taken with q̃0 ≥ 0),   R̃ = R(Q̃) = R_dᵀ R,   ω̃ = ω − R̃ᵀ ω_d
    q̃̇ = ½ (q̃0 ω̃ + q̃ × ω̃)
    s̄ = γ1 ϱ(q̃) + ω̃                                                           (eq32)
    τ = −(J0ω)×ω − J0 (ω × R̃ᵀω_d − R̃ᵀω̇_d) − γ1 J0 (ϱ'(q̃) ∘ q̃̇) − μ1 s̄ − Λ̂ ∘ sw(s̄)   (eq34)
    Λ̂̇ = λ |s̄|                                                                 (ad1, D22)

which gives ``J0 s̄̇ = −μ1 s̄ − Λ̂ ∘ sw(s̄)`` on the nominal plant.

Printed variant (``surface="paper"``, eq25–34 and ad1 as printed): R̃ = R R_dᵀ, ω̃ = ω − R̃ ω_d,
the linear surface s = γ1 q̃ + ω̃ fed back, Δ = q̃ ∘ q̃̇ scaled by c1/c2, the cross term
[ω̃]× R̃ ω_d, and Λ̂̇_i = λ‖s‖; no short-way flip.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax.numpy as jnp

from jaxquad.math import quaternion as quat
from jaxquad.math.quaternion import Quaternion
from jaxquad.math.smooth import fractional_power, switch
from jaxquad.math.vector import Vector3, cross, norm

__all__ = ["RHO_PATCHES", "SURFACES", "AttitudeGains", "AttitudeOptions", "attitude_error", "attitude_torque"]

SURFACES = ("corrected", "paper")
RHO_PATCHES = ("c1", "paper")


class AttitudeGains(NamedTuple):
    """Gains of the attitude loop (all scalars).

    Their scenario keys, units, defaults and ranges are declared once, in ``qasmc_gains.ATTITUDE``.

    Attributes:
        gamma1: γ1 > 0, weight of the attitude error in s̄ [rad/s].
        mu1: μ1 > 0, linear feedback gain on s̄ [N m s/rad].
        lam: λ > 0, adaptation rate of Λ̂ [N m/rad].
        Lambda_hat0: Vector3, initial switching gain Λ̂(0) [N m].
        eps: ε > 0, threshold of the fractional power [-].
        phi: φ > 0, boundary-layer width of the switching surrogate [rad/s].
        power: c = c1/c2 in (0, 1) [-].
    """

    gamma1: jnp.ndarray
    mu1: jnp.ndarray
    lam: jnp.ndarray
    Lambda_hat0: Vector3
    eps: jnp.ndarray
    phi: jnp.ndarray
    power: jnp.ndarray


@dataclass(frozen=True)
class AttitudeOptions:
    """Static options of the attitude loop.

    Attributes:
        surface: ``"corrected"`` (D13–D22 of docs/paper-deviations.md) or ``"paper"`` (eq25–34, ad1 as printed).
        rho_patch: ``"c1"`` (D19) or ``"paper"`` (eq33: ϱ(x) = x inside ε).
        switching: ``"boundary_layer"`` (clip(s/φ)), ``"tanh"`` or ``"sign"`` (the paper's).
    """

    surface: str = "corrected"
    rho_patch: str = "c1"
    switching: str = "boundary_layer"


def attitude_error(q: Quaternion, q_des: Quaternion, short_way=True) -> Quaternion:
    """``Q̃ = Q_d* ⊗ Q``, negated where q̃0 < 0 when ``short_way`` (the same rotation)."""
    q_err = quat.multiply(quat.conjugate(q_des), q)
    if short_way:
        q_err = q_err.scale(jnp.where(q_err.w < 0.0, -1.0, 1.0))
    return q_err


def attitude_torque(
    gains: AttitudeGains, options: AttitudeOptions, inertia, Lambda_hat, q, omega, q_des, omega_des, omega_des_dot
):
    """Body torque of the attitude loop (module docstring).

    Args:
        gains: AttitudeGains.
        options: AttitudeOptions (static).
        inertia: Vector3, nominal diag J0 in {B} [kg m²].
        Lambda_hat: Vector3, adaptive switching gain Λ̂ [N m].
        q: Quaternion Q; omega: Vector3 ω in {B} [rad/s].
        q_des: Quaternion Q_d; omega_des: Vector3 ω_d [rad/s]; omega_des_dot: Vector3 ω̇_d [rad/s²].

    Returns:
        torque (Vector3, {B}) [N m], Λ̂̇ (Vector3) [N m/s], s̄ (Vector3) [rad/s].
    """
    paper = options.surface == "paper"
    if options.surface not in SURFACES:
        raise ValueError(f"surface = {options.surface!r}: accepted values are {', '.join(SURFACES)}")
    q_err = attitude_error(q, q_des, short_way=not paper)
    q0_err, qv_err = q_err.w, q_err.vector
    if paper:  # eq25/eq27 as printed: ω̃ = ω − R R_dᵀ ω_d
        transport = lambda v: quat.rotate(q, quat.rotate(quat.conjugate(q_des), v))
    else:  # D14, D15: ω̃ = ω − R̃ᵀ ω_d with R̃ = R_dᵀ R = R(Q̃)
        transport = lambda v: quat.rotate(quat.conjugate(q_err), v)
    omega_des_body = transport(omega_des)
    omega_err = omega - omega_des_body
    qv_err_dot = 0.5 * (q0_err * omega_err + cross(qv_err, omega_err))
    rho_pairs = [fractional_power(e, gains.power, gains.eps, options.rho_patch) for e in qv_err]
    rho, rho_slope = (Vector3(*column) for column in zip(*rho_pairs))
    gyro = cross(inertia * omega, omega)
    if paper:
        surface = gains.gamma1 * qv_err + omega_err  # eq30, fed back by eq34 as printed
        feedforward = cross(omega_err, omega_des_body) - transport(omega_des_dot)
        surface_term = gains.gamma1 * gains.power * inertia * (qv_err * qv_err_dot)
        rate = gains.lam * norm(surface)
        Lambda_rate = Vector3(rate, rate, rate)
    else:
        surface = gains.gamma1 * rho + omega_err
        feedforward = cross(omega, omega_des_body) - transport(omega_des_dot)
        surface_term = gains.gamma1 * inertia * (rho_slope * qv_err_dot)
        Lambda_rate = gains.lam * surface.map(jnp.abs)
    torque = (
        -gyro
        - inertia * feedforward
        - surface_term
        - gains.mu1 * surface
        - Lambda_hat * surface.map(lambda s: switch(s, options.switching, gains.phi))
    )
    return torque, Lambda_rate, surface
