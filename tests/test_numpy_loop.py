"""The plain-NumPy closed loop of the benchmarks (finite-difference w_d) follows jaxquad's trajectory."""

import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from jaxquad.config import scenario
from jaxquad.sim.rollout import Simulator

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import numpy_loop


def test_numpy_loop_agrees_with_jaxquad_to_the_finite_difference_error():
    # The first second holds the whole transient (5.6 m, 93 deg initial error). Central differences
    # with h = 1e-4 s put about 1e-8 rad/s^2 of error in w_d'; over 3 s the positions differ by
    # 3e-8 m (measured), so 1e-6 m is the bound, and laws that differ in any term miss it by far.
    dt, n = 2e-3, 500
    setup = scenario.build(
        scenario.load(
            overrides=[
                f"integration.dt={dt}",
                f"integration.duration={n * dt}",
                "metrics.window=0.5",
                "metrics.settle_time=0.5",
            ]
        ),
        jnp.float64,
    )
    traj = Simulator(setup.controller, setup.config).run(setup.gains, setup.plant, setup.reference, setup.x0).trajectory
    _, pos, quat = numpy_loop.simulate(numpy_loop.initial_state(), dt, n, record=True)
    np.testing.assert_allclose(pos[0], traj.pos[0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(pos[:n], traj.pos, rtol=0, atol=1e-6)
    np.testing.assert_allclose(quat[:n], traj.quat, rtol=0, atol=1e-6)
    assert np.abs(pos[n - 1] - pos[0]).max() > 0.5  # it moved


def test_numpy_loop_batches_like_single_samples():
    offsets = np.array([[0.0, 0.0, 0.0], [0.3, -0.2, 0.1]])
    batched = numpy_loop.simulate(numpy_loop.initial_state((2,), offsets), 2e-3, 5)
    for i in range(2):
        single = numpy_loop.simulate(numpy_loop.initial_state((), offsets[i]), 2e-3, 5)
        for a, b in zip(batched, single):
            np.testing.assert_allclose(a[i], b, rtol=1e-14, atol=1e-14)
