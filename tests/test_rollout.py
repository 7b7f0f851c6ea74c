"""Rollouts: batched equals one-by-one, traced once, metrics equal a NumPy recomputation."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from components import components

from jaxquad.config import scenario
from jaxquad.sim.metrics import named_arrays
from jaxquad.sim.rollout import Plant, Simulator, rollout

HORIZON = 2.0


@pytest.fixture(scope="module")
def short(paper_setup):
    config = dataclasses.replace(paper_setup.config, duration=HORIZON, metrics_window=1.0, settle_time=0.5)
    return paper_setup, Simulator(paper_setup.controller, config, batch_axes=("gains", "plant", "x0"))


def _samples(setup, count, seed):
    """``count`` perturbed truths, initial states and gains, stacked on a leading axis."""
    rng = np.random.default_rng(seed)

    def perturb(tree, scale):
        return jax.tree.map(lambda a: a * (1.0 + scale * jnp.asarray(rng.uniform(-1, 1, a.shape))), tree)

    plants = [Plant(setup.plant.vehicle, perturb(setup.plant.truth, 0.3)) for _ in range(count)]
    x0s = [setup.x0._replace(pos=setup.x0.pos + components(rng.uniform(-1, 1, 3))) for _ in range(count)]
    gains = [perturb(setup.gains, 0.1) for _ in range(count)]
    stack = lambda items: jax.tree.map(lambda *xs: jnp.stack(xs), *items)
    return (gains, plants, x0s), (stack(gains), stack(plants), stack(x0s))


def test_batch_equals_single_runs(short):
    setup, sim = short
    (gains, plants, x0s), batched = _samples(setup, 8, seed=0)
    batch = sim.run_batch(batched[0], batched[1], setup.reference, batched[2])
    for i in range(8):
        single = sim.run(gains[i], plants[i], setup.reference, x0s[i])
        batch_metrics = named_arrays(batch.metrics)
        for name, a in named_arrays(single.metrics).items():
            np.testing.assert_allclose(batch_metrics[name][i], a, rtol=1e-12, atol=1e-12, err_msg=name)
        np.testing.assert_allclose(
            np.asarray(batch.trajectory.pos)[i], np.asarray(single.trajectory.pos), rtol=1e-12, atol=1e-12
        )


def test_traced_once_across_new_gains_and_samples(short):
    setup, sim = short
    sim.run(setup.gains, setup.plant, setup.reference, setup.x0)
    compiled = sim.compilations
    assert compiled >= 1  # the count sees the first compilation
    for seed in range(3):
        (gains, plants, x0s), _ = _samples(setup, 1, seed)
        sim.run(gains[0], plants[0], setup.reference, x0s[0])
    assert sim.compilations == compiled


def test_progress_reporting_does_not_change_the_result(short):
    setup, sim = short
    calls = []
    with_progress = jax.jit(
        lambda g: (
            rollout(
                setup.controller, sim.config, g, setup.plant, setup.reference, setup.x0, progress=calls.append
            ).metrics
        )
    )(setup.gains)
    jax.effects_barrier()
    plain = sim.run(setup.gains, setup.plant, setup.reference, setup.x0).metrics
    for a, b in zip(
        jax.tree.leaves(with_progress), jax.tree.leaves(plain)
    ):  # up to the rounding of a differently fused program
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-12, atol=1e-14)
    assert len(calls) >= 50


def test_streamed_metrics_equal_numpy_on_the_trajectory(short):
    setup, sim = short
    result = sim.run(setup.gains, setup.plant, setup.reference, setup.x0)
    traj = named_arrays(result.trajectory)
    m = result.metrics
    err = traj["pos"] - traj["pos_des"]
    window = traj["t"] >= HORIZON - 1.0 - 1e-9
    settled = traj["t"] >= 0.5 - 1e-9
    np.testing.assert_allclose(m.pos_rms, np.sqrt(np.mean(np.sum(err**2, axis=1))), rtol=1e-12)
    np.testing.assert_allclose(m.pos_rms_window_axis, np.sqrt(np.mean(err[window] ** 2, axis=0)), rtol=1e-12)
    np.testing.assert_allclose(m.pos_err_max_settled, np.max(np.linalg.norm(err[settled], axis=1)), rtol=1e-12)
    att = np.degrees(traj["att_err"])
    np.testing.assert_allclose(m.att_rms_window_deg, np.sqrt(np.mean(att[window] ** 2)), rtol=1e-12)
    np.testing.assert_allclose(m.att_max_deg, np.max(att), rtol=1e-12)
    np.testing.assert_allclose(m.thrust_peak, np.max(np.abs(traj["thrust"])), rtol=1e-12)
    np.testing.assert_allclose(m.torque_rms, np.sqrt(np.mean(traj["torque"] ** 2, axis=0)), rtol=1e-12)
    tv = np.sum(np.abs(np.diff(traj["torque"][window], axis=0)), axis=0) / 1.0
    np.testing.assert_allclose(m.torque_variation_rate, tv, rtol=1e-10)
    s = traj["surface"][window]
    np.testing.assert_allclose(m.surface_flip_rate, np.sum(s[1:] * s[:-1] < 0) / 1.0, rtol=1e-12)
    np.testing.assert_allclose(m.estimates_final.psi_hat, traj["estimates.psi_hat"][-1], rtol=1e-3)
    np.testing.assert_allclose(m.estimates_final.Lambda_hat, traj["estimates.Lambda_hat"][-1], rtol=1e-3)


@pytest.mark.slow  # about 5 minutes on the 2-core CI machine
def test_diverging_sample_is_flagged_frozen_and_isolated(paper_setup):
    """A loop broken by μ1 = 2 diverges: flagged with a time, no NaN before it, metrics finite,
    and a batch holding it leaves the other sample's result unchanged."""
    doc = scenario.load(overrides=["controller.attitude.mu1=2.0", "divergence.max_position_error=20.0"])
    broken = scenario.build(doc, jnp.float64)
    config = dataclasses.replace(broken.config, duration=20.0, metrics_window=5.0, settle_time=5.0)
    sim = Simulator(broken.controller, config, batch_axes=("gains",))
    bad = sim.run(broken.gains, broken.plant, broken.reference, broken.x0)
    assert bool(bad.metrics.diverged)
    t_div = float(bad.metrics.diverge_time)
    traj = bad.trajectory
    before = np.asarray(traj.t) < t_div
    assert before.sum() > 0
    for name, values in named_arrays(traj).items():
        assert np.all(np.isfinite(values[before])), name
    for name, value in named_arrays(bad.metrics).items():
        assert np.all(np.isfinite(value)), name
    both = jax.tree.map(lambda a, b: jnp.stack([a, b]), broken.gains, paper_setup.gains)
    batch = sim.run_batch(both, broken.plant, broken.reference, broken.x0)
    good = sim.run(paper_setup.gains, broken.plant, broken.reference, broken.x0)
    np.testing.assert_array_equal(np.asarray(batch.metrics.diverged), [True, False])
    np.testing.assert_allclose(np.asarray(batch.metrics.pos_rms)[1], np.asarray(good.metrics.pos_rms), rtol=1e-12)
    grad = jax.grad(
        lambda g: (
            rollout(
                broken.controller,
                dataclasses.replace(config, log_every=0),
                g,
                broken.plant,
                broken.reference,
                broken.x0,
            ).metrics.pos_rms
        )
    )(broken.gains)
    assert all(np.all(np.isfinite(np.asarray(leaf))) for leaf in jax.tree.leaves(grad))


@pytest.mark.parametrize(
    "axes, line",
    [
        (("plant", "bogus"), "batch_axes = ['bogus']: expected one or more of gains, plant, ref, x0"),
        ((), "batch_axes = []: expected one or more of gains, plant, ref, x0"),
    ],
)
def test_bad_batch_axes_are_one_line_errors_naming_them(paper_setup, axes, line):
    with pytest.raises(ValueError) as error:
        Simulator(paper_setup.controller, paper_setup.config, batch_axes=axes)
    assert str(error.value) == line
