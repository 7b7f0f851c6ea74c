"""float32 runs: the rebased reference, the epoch clock, and the default scenario's metrics against float64."""

import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad import trajectories
from jaxquad.config import scenario
from jaxquad.math.vector import Vector3
from jaxquad.sim.closed_loop import ClosedLoop
from jaxquad.sim.time_loop import EPOCH_SECONDS, clock

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import precision

F64 = jnp.float64


def _random_reference(rng) -> trajectories.Reference:
    """A member of the family with every coefficient nonzero: drift, phases and a swinging yaw."""
    curve = trajectories.lissajous(
        rng.normal(size=3),
        rng.uniform(0.5, 3.0, 3),
        rng.uniform(0.1, 2.0, 3),
        rng.uniform(-3.0, 3.0, 3),
        yaw_coeffs=(0.4, 0.05, 0.3, 0.7, 1.1),
    )
    return curve._replace(velocity=Vector3.from_array(jnp.asarray(rng.normal(size=3) * 0.3, F64)))


@pytest.mark.parametrize("start", [0.0, 1.0, 37.25, 95.0, 1.0e4])
def test_the_rebased_reference_at_tau_is_the_reference_at_start_plus_tau(start):
    ref = _random_reference(np.random.default_rng(int(start)))
    rebased = trajectories.rebased(ref, jnp.asarray(start, F64))
    for tau in (0.0, 0.3e-3, 0.999, 2.5):
        t = jnp.asarray(start + tau, F64)
        expected = [v.stack() for v in trajectories.position_derivatives(ref, t, 4)]
        expected_yaw = trajectories.yaw_derivatives(ref, t)
        got = [v.stack() for v in trajectories.position_derivatives(rebased, jnp.asarray(tau, F64), 4)]
        got_yaw = trajectories.yaw_derivatives(rebased, jnp.asarray(tau, F64))
        # the phases differ by a multiple of 2π rounded at |Ω t| ≤ 2e4 rad: 4e-12 rad of float64
        for a, b in zip(got + list(got_yaw), expected + list(expected_yaw), strict=True):
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-10 * (1.0 + start))


def test_rebased_phases_are_reduced_to_one_turn():
    ref = _random_reference(np.random.default_rng(3))
    rebased = trajectories.rebased(ref, jnp.asarray(1.0e4, F64))
    phases = np.asarray([*rebased.phase, rebased.yaw.phase])
    assert np.all((phases >= 0.0) & (phases < 2.0 * np.pi))


def _loop(dtype):
    setup = scenario.build(scenario.load(), dtype)
    return ClosedLoop(setup.controller, setup.config, setup.gains, setup.plant, setup.reference)


def test_the_float32_clock_restarts_every_epoch_and_keeps_the_reference_smooth():
    loop32 = _loop(jnp.float32)
    per_epoch = round(EPOCH_SECONDS / loop32.config.step)
    ks = np.arange(95_000, 95_000 + 3 * per_epoch)

    def clocked(k):
        on_clock, tau = clock(loop32, k, jnp.float32)
        return tau, on_clock.epoch, trajectories.position(on_clock.ref, tau).stack()

    tau, epoch, p_clock = jax.vmap(clocked)(jnp.asarray(ks, jnp.int32))
    np.testing.assert_array_equal(np.asarray(epoch), (ks // per_epoch).astype(np.float32))  # whole seconds, exact
    np.testing.assert_array_equal(np.asarray(tau), (ks % per_epoch).astype(np.float32) * np.float32(1e-3))
    ref = jax.tree.map(lambda a: a.astype(F64), loop32.ref)  # the float32 run's curve, evaluated in float64
    exact = jax.vmap(lambda t: trajectories.position(ref, t).stack())(jnp.asarray(ks * 1e-3, F64))
    plain = jax.vmap(lambda k: trajectories.position(loop32.ref, k.astype(jnp.float32) * 1e-3).stack())(
        jnp.asarray(ks, jnp.int32)
    )
    # The error of p_d from step to step inside an epoch: on the epoch clock it is the round-off of
    # one evaluation (measured RMS 2.9e-7, 7.5e-8, 1.1e-7 m); at the plain float32 time t ~ 95 s
    # (resolution 7.6e-6 s) the phase Ω t rounds afresh each step (2.3e-6, 1.5e-6, 2.0e-7 m).
    inside = (ks[1:] % per_epoch) != 0
    jitter = lambda p: np.sqrt(np.mean(np.diff(np.asarray(p, np.float64) - exact, axis=0)[inside] ** 2, axis=0))
    assert np.all(jitter(p_clock) < 2 * np.spacing(np.float32(3.0)))
    assert np.all(jitter(plain)[:2] > 4 * jitter(p_clock)[:2])


def test_a_float64_loop_keeps_the_runs_own_time():
    loop = _loop(F64)
    on_clock, t = clock(loop, jnp.asarray(95_123, jnp.int32), F64)
    assert on_clock is loop and on_clock.epoch is None
    assert float(t) == 95_123 * 1e-3


@pytest.fixture(scope="module")
def compared():
    return precision.measure()


def test_every_metric_of_the_default_scenario_in_float32_is_within_one_percent_of_float64(compared):
    differences = {key: row["relative_difference"] for key, row in compared.items() if key not in precision.CHATTERING}
    # measured: at most 2.4e-3 (the window's attitude maximum)
    assert max(differences.values()) < 0.01, differences


def test_evaluating_the_float64_law_along_its_run_gives_the_runs_chattering_metrics(compared):
    for key in precision.CHATTERING:
        # the same sums, fused differently: measured 1.3e-9 relative on the z axis (1.7e-12 N m/s)
        np.testing.assert_allclose(compared[key]["float64 law"], compared[key]["float64"], rtol=1e-7)


def test_float32_chattering_is_at_the_evaluation_floor_and_the_clock_removed_the_phase_jitter(compared):
    variation, flips = compared["torque_variation_rate"], compared["surface_flip_rate"]
    # measured: the run's torque variation is 0.99-1.00x the floor per axis, its flips 2.1/s against 2.3/s
    np.testing.assert_allclose(variation["float32"], variation["evaluation floor"], rtol=0.1)
    assert abs(flips["float32"] - flips["evaluation floor"]) <= 0.5  # 5 flips in the 10 s window
    # at the plain float32 time the rounded phase Ω t makes 7-9x the variation (measured)
    assert np.all(np.asarray(variation["evaluation, plain time"]) > 5 * np.asarray(variation["evaluation floor"]))
    # the floor lies above what holding the state in float32 costs, never below
    assert np.all(np.asarray(variation["evaluation floor"]) >= np.asarray(variation["storage floor"]))
