"""The QABC + QASMC closed loop written the way a plain NumPy user would, for the benchmarks.

The corrected laws of docs/equations.md on its default "paper" scenario:
plant with ``m(t) = m0 (1 + a_m sin(w_m t + phi_m))``, ``J_ii(t) = J0_ii (1 + a_J sin(w_J t + phi_i))``
and the ``-J'w`` term; exact backstepping F with the singularity guard; the corrected thrust and
attitude command; the QASMC torque with the C1 patch of rho and the boundary-layer switch; the
adaptive laws of psi_hat and Lambda_hat. RK4 with the controller evaluated at every stage; the
quaternion is renormalised after each step.

Unlike jaxquad (forward-mode AD), the desired body rate and its derivative are **central finite
differences** of Q_d along the controller's nominal vector field ``f`` on ``y = (p, v, psi_hat, Q, w)``
(``v' = g e3 - (thrust/m0) R(Q) e3``, ``psi_hat' = eta * v_err**2``, ``Q' = Q x [0, w] / 2``, ``w' = 0``)::

    Q_d'(y)    ~ [Q_d(y + h f(y), t + h) - Q_d(y - h f(y), t - h)] / 2h,   w_d = 2 vec(Q_d* x Q_d')
    w_d'(y)    ~ [w_d(y + h f(y), t + h) - w_d(y - h f(y), t - h)] / 2h

with ``h = 1e-4`` s: truncation error O(h^2) and round-off O(eps/h^2), about 1e-8 in w_d' in float64.
Each controller evaluation thus runs the position loop 13 times.

Every array carries any leading batch shape: ``(3,)`` vectors for one sample, ``(B, 3)`` for B
samples at once (``simulate`` takes either).
"""

from __future__ import annotations

import numpy as np

__all__ = ["PAPER", "initial_state", "simulate"]

# The default "paper" scenario (docs/equations.md, "The default scenario").
PAPER = dict(
    mass=3.5,
    inertia=np.array([2.0, 2.0, 3.5]),
    gravity=9.8,
    mass_amplitude=0.2,
    mass_frequency=0.5,
    mass_phase=0.0,
    inertia_amplitude=0.2,
    inertia_frequency=0.7,
    inertia_phase=np.array([0.0, 1.0, 2.0]),
    ref_center=np.array([0.0, 0.0, -3.0]),
    ref_amplitude=np.array([3.0, 1.5, -1.0]),
    ref_frequency=np.array([0.3, 0.6, 0.15]),
    theta=np.array([0.8, 0.5, 0.4]),
    eta=0.5,
    psi_hat0=2.0,
    gamma1=10.0,
    power=0.6,
    mu1=10.0,
    lam=0.2,
    Lambda_hat0=1.0,
    eps=0.01,
    phi=0.05,
    max_tilt=np.radians(80.0),
    vertical_margin=0.5,
    position_error=np.array([-4.0, 3.0, 2.5]),
    velocity=np.array([1.0, -1.0, 0.5]),
    attitude_axis=np.array([1.0, -0.6, 0.8]),
    attitude_angle=np.radians(100.0),
    omega=np.array([0.5, -0.8, 0.4]),
)
STEP = 1e-4  # finite-difference step h [s]
E3 = np.array([0.0, 0.0, 1.0])


def qmul(a, b):
    """Hamilton product, scalar first; (..., 4) x (..., 4)."""
    a0, av, b0, bv = a[..., :1], a[..., 1:], b[..., :1], b[..., 1:]
    scalar = a0 * b0 - np.sum(av * bv, axis=-1, keepdims=True)
    return np.concatenate([scalar, a0 * bv + b0 * av + np.cross(av, bv)], axis=-1)


def conj(q):
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def rotate(q, v):
    """R(Q) v, body to inertial."""
    t = 2.0 * np.cross(q[..., 1:], v)
    return v + q[..., :1] * t + np.cross(q[..., 1:], t)


def reference(t, s=PAPER):
    """p_d, p_d', p_d'' at time t (scalar) [m, m/s, m/s^2]."""
    arg = s["ref_frequency"] * t
    a, w = s["ref_amplitude"], s["ref_frequency"]
    return s["ref_center"] + a * np.sin(arg), a * w * np.cos(arg), -a * w * w * np.sin(arg)


def position_loop(y, t, s=PAPER):
    """Q_d (..., 4), thrust (..., 1) [N] and v_err (..., 3) of the QABC law with the guard."""
    pos, vel, psi_hat = y[0], y[1], y[2]
    pos_des, vel_des, acc_des = reference(t, s)
    theta, g = s["theta"], s["gravity"]
    pos_err = pos - pos_des
    vel_err = vel - (-theta * pos_err + vel_des)
    accel = (theta * theta - 1.0) * pos_err - (theta + psi_hat) * vel_err + acc_des
    fz = np.minimum(accel[..., 2:], g - s["vertical_margin"])
    horizontal = accel[..., :2]
    norm = np.linalg.norm(horizontal, axis=-1, keepdims=True)
    allowed = np.tan(s["max_tilt"]) * (g - fz)
    horizontal = np.where(norm > allowed, horizontal * allowed / np.maximum(norm, 1e-300), horizontal)
    fx, fy, vertical = horizontal[..., :1], horizontal[..., 1:], g - fz
    specific = np.sqrt(fx * fx + fy * fy + vertical * vertical)
    q_des = np.concatenate([specific + vertical, fy, -fx, np.zeros_like(fx)], axis=-1)
    q_des /= np.linalg.norm(q_des, axis=-1, keepdims=True)
    return q_des, s["mass"] * specific, vel_err


def nominal_field(y, t, s=PAPER):
    """f(y): the controller's model of y' = (p', v', psi_hat', Q', w' = 0)."""
    _, vel, _, q, omega = y
    _, thrust, vel_err = position_loop(y, t, s)
    accel = s["gravity"] * E3 - thrust / s["mass"] * rotate(q, E3)
    q_dot = 0.5 * qmul(q, np.concatenate([np.zeros_like(omega[..., :1]), omega], axis=-1))
    return (vel, accel, s["eta"] * vel_err * vel_err, q_dot, np.zeros_like(omega))


def _shift(y, dy, h):
    return tuple(a + h * b for a, b in zip(y, dy))


def desired_rate(y, t, s=PAPER):
    """w_d (..., 3) [rad/s] by a central difference of Q_d along f (module docstring)."""
    f = nominal_field(y, t, s)
    q_des = position_loop(y, t, s)[0]
    ahead = position_loop(_shift(y, f, STEP), t + STEP, s)[0]
    behind = position_loop(_shift(y, f, -STEP), t - STEP, s)[0]
    return 2.0 * qmul(conj(q_des), (ahead - behind) / (2.0 * STEP))[..., 1:], q_des, f


def controller(y, lambda_hat, t, s=PAPER):
    """Thrust (..., 1) [N], torque (..., 3) [N m] and the rates of psi_hat and Lambda_hat."""
    omega_des, q_des, f = desired_rate(y, t, s)
    omega_des_dot = (
        desired_rate(_shift(y, f, STEP), t + STEP, s)[0] - desired_rate(_shift(y, f, -STEP), t - STEP, s)[0]
    ) / (2.0 * STEP)
    _, thrust, vel_err = position_loop(y, t, s)
    q, omega = y[3], y[4]
    q_err = qmul(conj(q_des), q)
    q_err = np.where(q_err[..., :1] < 0.0, -q_err, q_err)
    transport = lambda v: rotate(conj(q_err), v)
    omega_des_body = transport(omega_des)
    omega_err = omega - omega_des_body
    qv = q_err[..., 1:]
    qv_dot = 0.5 * (q_err[..., :1] * omega_err + np.cross(qv, omega_err))
    c, eps = s["power"], s["eps"]
    mag = np.abs(qv)
    outside = mag > eps
    safe = np.maximum(mag, eps)
    r1, r2 = (2.0 - c) * eps ** (c - 1.0), (c - 1.0) * eps ** (c - 2.0)
    rho = np.where(outside, np.sign(qv) * safe**c, r1 * qv + r2 * qv * mag)
    rho_slope = np.where(outside, c * safe ** (c - 1.0), r1 + 2.0 * r2 * mag)
    surface = s["gamma1"] * rho + omega_err
    inertia = s["inertia"]
    torque = (
        -np.cross(inertia * omega, omega)
        - inertia * (np.cross(omega, omega_des_body) - transport(omega_des_dot))
        - s["gamma1"] * inertia * (rho_slope * qv_dot)
        - s["mu1"] * surface
        - lambda_hat * np.clip(surface / s["phi"], -1.0, 1.0)
    )
    return thrust, torque, s["eta"] * vel_err * vel_err, s["lam"] * np.abs(surface)


def closed_loop(state, t, s=PAPER):
    """Derivative of the state (p, v, Q, w, psi_hat, Lambda_hat) with the true m(t), J(t)."""
    pos, vel, q, omega, psi_hat, lambda_hat = state
    thrust, torque, psi_rate, lambda_rate = controller((pos, vel, psi_hat, q, omega), lambda_hat, t, s)
    mass = s["mass"] * (1.0 + s["mass_amplitude"] * np.sin(s["mass_frequency"] * t + s["mass_phase"]))
    arg = s["inertia_frequency"] * t + s["inertia_phase"]
    inertia = s["inertia"] * (1.0 + s["inertia_amplitude"] * np.sin(arg))
    inertia_rate = s["inertia"] * s["inertia_amplitude"] * s["inertia_frequency"] * np.cos(arg)
    accel = s["gravity"] * E3 - thrust / mass * rotate(q, E3)
    q_dot = 0.5 * qmul(q, np.concatenate([np.zeros_like(omega[..., :1]), omega], axis=-1))
    omega_dot = (np.cross(inertia * omega, omega) + torque - inertia_rate * omega) / inertia
    return (vel, accel, q_dot, omega_dot, psi_rate, lambda_rate)


def initial_state(batch=(), position_offset=None, s=PAPER):
    """The scenario's initial state for a batch shape, with optional (batch + (3,)) position offsets [m]."""
    axis = s["attitude_axis"] / np.linalg.norm(s["attitude_axis"])
    half = 0.5 * s["attitude_angle"]
    q0 = np.concatenate([[np.cos(half)], np.sin(half) * axis])
    full = lambda v, n: np.broadcast_to(np.asarray(v, float), tuple(batch) + (n,)).copy()
    pos = full(reference(0.0, s)[0] + s["position_error"], 3)
    if position_offset is not None:
        pos = pos + position_offset
    return (
        pos,
        full(s["velocity"], 3),
        full(q0, 4),
        full(s["omega"], 3),
        full(s["psi_hat0"], 3),
        full(s["Lambda_hat0"], 3),
    )


def simulate(state, dt, n_steps, s=PAPER, record=False):
    """RK4 over n_steps of dt [s] from ``state``; returns the final state, and with ``record`` the
    positions (n_steps + 1, ..., 3) and quaternions (n_steps + 1, ..., 4) at every step."""
    positions, quaternions = [state[0]], [state[2]]
    for k in range(n_steps):
        t = k * dt
        k1 = closed_loop(state, t, s)
        k2 = closed_loop(_shift(state, k1, 0.5 * dt), t + 0.5 * dt, s)
        k3 = closed_loop(_shift(state, k2, 0.5 * dt), t + 0.5 * dt, s)
        k4 = closed_loop(_shift(state, k3, dt), t + dt, s)
        state = tuple(y + dt / 6.0 * (a + 2.0 * b + 2.0 * c + d) for y, a, b, c, d in zip(state, k1, k2, k3, k4))
        pos, vel, q, omega, psi_hat, lambda_hat = state
        state = (pos, vel, q / np.linalg.norm(q, axis=-1, keepdims=True), omega, psi_hat, lambda_hat)
        if record:
            positions.append(state[0])
            quaternions.append(state[2])
    return (state, np.stack(positions), np.stack(quaternions)) if record else state
