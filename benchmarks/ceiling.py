"""The speed-of-light closed loop of the throughput benchmark: the leanest quadrotor loop JAX runs.

A PD-controlled quaternion quadrotor on jaxquad's default reference (the "paper" figure-8,
``p_d(t) = c + a sin(w t)`` per axis), z down, thrust along −b3::

    p' = v,   v' = g e3 − (T/m) R(q) e3,   q' = q ⊗ (0, ω) / 2,   ω' = J⁻¹ (τ − ω × J ω)

Position PD: ``a = p_d'' − kp (p − p_d) − kd (v − p_d')``; thrust ``T = m |g e3 − a|`` along the unit
vector ``b3 = (g e3 − a) / |g e3 − a|``, desired attitude the shortest rotation taking e3 to b3 (no
yaw). Attitude PD on the quaternion error ``q_e = q_d* ⊗ q`` (shortest way): ``τ = J (−k_att vec(q_e)
− k_rate ω) + ω × J ω``.

It is written for speed and nothing else: structure of arrays (every state component one (batch,)
array, so every operation is element-wise over the batch), RK4, one ``lax.scan`` over steps, no
logging, no divergence checks, one online metric (the running sum of ‖p − p_d‖²), each device's share
of the batch run as blocks of lanes as in jaxquad's Monte Carlo chunks (``simulate``). With
``control_every_stage`` the controller is evaluated at each RK4 stage (jaxquad's continuous mode),
otherwise once per step and held over it (sampled mode, zero-order hold). The batch axis is sharded
over all devices as in ``jaxquad.studies.montecarlo``. Per sample, mass and initial position are
dispersed.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxquad.sim.blocks import block_lanes, in_blocks

__all__ = [
    "PARAMS",
    "Command",
    "State",
    "batch",
    "controller",
    "derivative",
    "reference",
    "rk4_step",
    "sharded_batch",
    "simulate",
]

# The vehicle and the reference of jaxquad's "paper" scenario; PD gains: position poles at −2 rad/s
# (double), attitude poles at −10 rad/s (double).
PARAMS = dict(
    gravity=9.8,
    inertia=(2.0, 2.0, 3.5),
    ref_center=(0.0, 0.0, -3.0),
    ref_amplitude=(3.0, 1.5, -1.0),
    ref_frequency=(0.3, 0.6, 0.15),
    kp=4.0,
    kd=4.0,
    k_att=200.0,
    k_rate=20.0,
)


class State(NamedTuple):
    """The plant state in structure-of-arrays form, each field a (batch,) array.

    Position p and velocity v {I} [m, m/s], z down; quaternion q (scalar first, body to inertial);
    body rate ω {B} [rad/s].
    """

    px: jax.Array
    py: jax.Array
    pz: jax.Array
    vx: jax.Array
    vy: jax.Array
    vz: jax.Array
    qw: jax.Array
    qx: jax.Array
    qy: jax.Array
    qz: jax.Array
    wx: jax.Array
    wy: jax.Array
    wz: jax.Array


class Command(NamedTuple):
    """Thrust T [N] and body torque τ [N m], each a (batch,) array."""

    thrust: jax.Array
    tx: jax.Array
    ty: jax.Array
    tz: jax.Array


def reference(t):
    """``p_d``, ``p_d'``, ``p_d''`` at time ``t``: three tuples of three scalars."""
    args = [w * t for w in PARAMS["ref_frequency"]]
    pairs = zip(PARAMS["ref_center"], PARAMS["ref_amplitude"], PARAMS["ref_frequency"], args)
    return zip(*((c + a * jnp.sin(x), a * w * jnp.cos(x), -a * w * w * jnp.sin(x)) for c, a, w, x in pairs))


def controller(s: State, mass, t) -> Command:
    """The position and attitude PD laws (module docstring)."""
    g, kp, kd = PARAMS["gravity"], PARAMS["kp"], PARAMS["kd"]
    (px_d, py_d, pz_d), (vx_d, vy_d, vz_d), (ax_d, ay_d, az_d) = reference(t)
    fx = -(ax_d - kp * (s.px - px_d) - kd * (s.vx - vx_d))
    fy = -(ay_d - kp * (s.py - py_d) - kd * (s.vy - vy_d))
    fz = g - (az_d - kp * (s.pz - pz_d) - kd * (s.vz - vz_d))
    specific = jnp.sqrt(fx * fx + fy * fy + fz * fz)
    # q_d = (1 + b3·e3, e3 × b3) / norm, with b3 = f / |f|; written unnormalised in f
    dw, dx, dy = specific + fz, -fy, fx
    scale = jax.lax.rsqrt(dw * dw + dx * dx + dy * dy)
    dw, dx, dy = dw * scale, dx * scale, dy * scale
    # q_e = q_d* ⊗ q (q_d has no z component), sign chosen for the shortest rotation
    ew = dw * s.qw + dx * s.qx + dy * s.qy
    ex = dw * s.qx - dx * s.qw - dy * s.qz
    ey = dw * s.qy + dx * s.qz - dy * s.qw
    ez = dw * s.qz - dx * s.qy + dy * s.qx
    sign = 1.0 - 2.0 * (ew < 0).astype(ew.dtype)
    k_att, k_rate = PARAMS["k_att"], PARAMS["k_rate"]
    jx, jy, jz = PARAMS["inertia"]
    return Command(
        thrust=mass * specific,
        tx=jx * (-k_att * sign * ex - k_rate * s.wx) + (jz - jy) * s.wy * s.wz,
        ty=jy * (-k_att * sign * ey - k_rate * s.wy) + (jx - jz) * s.wz * s.wx,
        tz=jz * (-k_att * sign * ez - k_rate * s.wz) + (jy - jx) * s.wx * s.wy,
    )


def derivative(s: State, u: Command, mass) -> State:
    """The plant's state derivative under command ``u`` (module docstring)."""
    jx, jy, jz = PARAMS["inertia"]
    a = u.thrust / mass  # specific thrust; R(q) e3 = (2(xz + wy), 2(yz − wx), w² − x² − y² + z²)
    return State(
        px=s.vx,
        py=s.vy,
        pz=s.vz,
        vx=-a * 2.0 * (s.qx * s.qz + s.qw * s.qy),
        vy=-a * 2.0 * (s.qy * s.qz - s.qw * s.qx),
        vz=PARAMS["gravity"] - a * (s.qw * s.qw - s.qx * s.qx - s.qy * s.qy + s.qz * s.qz),
        qw=-0.5 * (s.qx * s.wx + s.qy * s.wy + s.qz * s.wz),
        qx=0.5 * (s.qw * s.wx + s.qy * s.wz - s.qz * s.wy),
        qy=0.5 * (s.qw * s.wy + s.qz * s.wx - s.qx * s.wz),
        qz=0.5 * (s.qw * s.wz + s.qx * s.wy - s.qy * s.wx),
        wx=(u.tx - (jz - jy) * s.wy * s.wz) / jx,
        wy=(u.ty - (jx - jz) * s.wz * s.wx) / jy,
        wz=(u.tz - (jy - jx) * s.wx * s.wy) / jz,
    )


def _axpy(s: State, ds: State, h) -> State:
    """``s + h ds``, field by field."""
    return State(*(a + h * b for a, b in zip(s, ds)))


def _normalized(s: State) -> State:
    """``s`` with a unit quaternion."""
    scale = jax.lax.rsqrt(s.qw * s.qw + s.qx * s.qx + s.qy * s.qy + s.qz * s.qz)
    return s._replace(qw=s.qw * scale, qx=s.qx * scale, qy=s.qy * scale, qz=s.qz * scale)


def rk4_step(s: State, mass, t, dt, control_every_stage: bool) -> State:
    """One RK4 step of length ``dt`` from time ``t``; the controller at every stage or held."""
    held = controller(s, mass, t)
    field = lambda x, tau: derivative(x, controller(x, mass, tau) if control_every_stage else held, mass)
    k1 = derivative(s, held, mass)
    k2 = field(_axpy(s, k1, 0.5 * dt), t + 0.5 * dt)
    k3 = field(_axpy(s, k2, 0.5 * dt), t + 0.5 * dt)
    k4 = field(_axpy(s, k3, dt), t + dt)
    increment = State(*((a + 2.0 * b + 2.0 * c + d) for a, b, c, d in zip(k1, k2, k3, k4)))
    return _normalized(_axpy(s, increment, dt / 6.0))


def _run(s0: State, mass, dt, n_steps: int, control_every_stage: bool):
    """``simulate`` of one block."""

    def step(carry, k):
        s, squared = carry
        t = k.astype(s.px.dtype) * dt
        (px_d, py_d, pz_d), _, _ = reference(t)
        squared = squared + (s.px - px_d) ** 2 + (s.py - py_d) ** 2 + (s.pz - pz_d) ** 2
        return (rk4_step(s, mass, t, dt, control_every_stage), squared), None

    (s, squared), _ = jax.lax.scan(step, (s0, jnp.zeros_like(s0.px)), jnp.arange(n_steps))
    return s, squared


@functools.partial(jax.jit, static_argnames=("dt", "n_steps", "control_every_stage", "devices"))
def simulate(s0: State, mass, dt, n_steps: int, control_every_stage: bool = True, devices: int = 1):
    """``n_steps`` RK4 steps of ``dt`` [s] from ``s0`` at t = 0 with per-sample ``mass`` [kg] (batch,).

    The batch is ``devices`` equal shares (sharded over that many devices, ``sharded_batch``), each run
    as a ``lax.map`` over blocks of ``block_lanes`` lanes (``jaxquad.sim.blocks.in_blocks``), as
    jaxquad's Monte Carlo chunks are: timed in turn, blocks of 512 lanes ran the held loop 1.3x and the
    every-stage loop 1.04-1.09x as fast as one vmap over a device's 2048 or 8192 lanes, and blocks of
    128 float32 lanes, each compiled as one kernel under ``jaxquad.sim.xla_flags``, 1.4x and 1.7x as
    fast as blocks of 512.

    Returns ``(final State, sum over steps of ‖p − p_d‖² at the start of each step (batch,) [m²])``.
    """
    run = lambda b: _run(*b, dt, n_steps, control_every_stage)
    return in_blocks(run, (s0, mass), block_lanes(mass.shape[0] // devices, mass.dtype.itemsize), devices)


def batch(size: int, dtype, seed: int = 0):
    """``(State, mass)`` of ``size`` samples on the host: at rest, level, at the reference's start
    plus a normal(0, 0.5 m) offset per axis; mass uniform in [3.0, 4.0] kg."""
    rng = np.random.default_rng(seed)
    offset = rng.normal(0.0, 0.5, (3, size))
    zeros, ones = np.zeros(size), np.ones(size)
    fields = [c + d for c, d in zip(PARAMS["ref_center"], offset)] + [zeros] * 3 + [ones] + [zeros] * 6
    mass = rng.uniform(3.0, 4.0, size)
    return State(*(np.asarray(f, dtype) for f in fields)), np.asarray(mass, dtype)


def sharded_batch(size: int, dtype, seed: int = 0):
    """``batch`` placed on a 1-D mesh of all devices, the sample axis sharded (``size`` a multiple of
    the device count)."""
    sharding = NamedSharding(Mesh(np.asarray(jax.devices()), ("sample",)), PartitionSpec("sample"))
    return jax.device_put(batch(size, dtype, seed), sharding)
