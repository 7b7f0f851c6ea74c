"""The speed-of-light loop of the throughput benchmark integrates its ODE and flies its figure-8."""

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import ceiling

from jaxquad.sim import blocks

DT = 1e-3


def _closed_loop_field(mass: float):
    """The closed loop's vector field ``f(t, y)`` on a flat state (13,), for SciPy."""

    def field(t, y):
        s = ceiling.State(*(y[:, None]))
        m = jnp.full((1,), mass)
        return jnp.stack(ceiling.derivative(s, ceiling.controller(s, m, t), m))[:, 0]

    return jax.jit(field)


def test_rk4_matches_an_adaptive_solve_of_the_same_ode():
    # RK4 at 1 ms has a local error of about dt^5 |f^(5)|: the two solutions agree to 6e-12
    # (measured); an error in a stage's time or weight moves them apart by more than 1e-6.
    s0, mass = ceiling.batch(1, np.float64)
    n = 2000
    s, _ = ceiling.simulate(s0, mass, DT, n)
    exact = solve_ivp(
        _closed_loop_field(float(mass[0])), (0.0, n * DT), np.concatenate(s0), method="DOP853", rtol=1e-12, atol=1e-12
    )
    assert exact.success
    np.testing.assert_allclose(np.concatenate(s), exact.y[:, -1], rtol=0, atol=1e-8)
    assert np.abs(np.concatenate(s) - np.concatenate(s0)).max() > 0.5  # it moved


def test_it_tracks_the_figure_eight_from_dispersed_starts():
    # From 0.5 m (std) initial offsets at rest the PD loop converges in about 3 s (double poles at
    # -2 rad/s) and then lags the 0.3 rad/s figure-8 by about 1 cm (measured).
    s0, mass = ceiling.batch(8, np.float64, seed=1)
    n = 10_000
    s, squared = ceiling.simulate(s0, mass, DT, n)
    (px, py, pz), _, _ = ceiling.reference(n * DT)
    final_error = np.sqrt((s.px - px) ** 2 + (s.py - py) ** 2 + (s.pz - pz) ** 2)
    assert np.all(final_error < 0.02), final_error
    assert np.all(np.sqrt(squared / n) < 0.5)
    assert np.all(np.abs(np.asarray(s.qw) ** 2 + s.qx**2 + s.qy**2 + s.qz**2 - 1.0) < 1e-12)


def test_held_command_differs_from_every_stage_by_order_dt():
    # Holding the command over a step is a first-order perturbation of the continuous loop: after
    # 1 s the states differ by 4e-3 (measured, in the body rate).
    s0, mass = ceiling.batch(4, np.float64, seed=2)
    every, _ = ceiling.simulate(s0, mass, DT, 1000)
    held, _ = ceiling.simulate(s0, mass, DT, 1000, control_every_stage=False)
    gap = max(np.abs(a - b).max() for a, b in zip(every, held))
    assert 1e-4 < gap < 2e-2, gap


def test_blocks_of_lanes_equal_one_vmap_to_rounding(monkeypatch):
    # Two devices' shares of 4 lanes as one block each, then as 2 blocks of 2 lanes.
    s0, mass = ceiling.batch(8, np.float64, seed=3)
    whole = ceiling.simulate(s0, mass, DT, 500, devices=2)
    monkeypatch.setattr(blocks, "BLOCK_BYTES", 2 * 8)  # 2 float64 lanes
    ceiling.simulate.clear_cache()  # the block is read when the function is traced
    blocked = ceiling.simulate(s0, mass, DT, 500, devices=2)
    for a, b in zip(jax.tree.leaves(whole), jax.tree.leaves(blocked)):
        np.testing.assert_allclose(b, a, rtol=1e-12, atol=0)
