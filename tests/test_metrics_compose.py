"""Metrics compose: a new metric is one (init, update, finalize) triple in a chain, and it reaches the
rollout's result with its unit; the shipped chain equals its metrics accumulated one by one, step by
step, over the samples of a short rollout's trajectory."""

import dataclasses
from typing import Annotated, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad.math.vector import Vector3, norm
from jaxquad.sim import metrics
from jaxquad.sim.rollout import rollout

HORIZON = 1.0


class _SettledTiltScores(NamedTuple):
    settled_att_peak_deg: Annotated[jnp.ndarray, "deg"]


# a new metric: the largest attitude error once settled, in degrees
SETTLED_TILT = metrics.Metric(
    init=lambda dtype: jnp.zeros((), dtype),
    update=lambda peak, sample, w: jnp.where(w.settled, jnp.maximum(peak, sample.att_err), peak),
    finalize=lambda peak, counts, window: _SettledTiltScores(jnp.rad2deg(peak)),
    scores=_SettledTiltScores,
)


@pytest.fixture(scope="module")
def short(paper_setup):
    config = dataclasses.replace(paper_setup.config, duration=HORIZON, metrics_window=0.5, settle_time=0.3)
    run = lambda metric: jax.jit(
        lambda g: rollout(
            paper_setup.controller, config, g, paper_setup.plant, paper_setup.reference, paper_setup.x0, metric=metric
        )
    )(paper_setup.gains)
    return config, run


def test_a_new_metric_is_one_triple_in_the_chain(short):
    config, run = short
    shipped = run(metrics.SHIPPED)
    extended = run(metrics.chain(metrics.SHIPPED, SETTLED_TILT)).metrics
    assert extended._fields == (*metrics.Metrics._fields[:-3], "settled_att_peak_deg", *metrics.Outcome._fields)
    units = metrics.units(extended.estimates_final, metrics.chain(metrics.SHIPPED, SETTLED_TILT))
    assert units == {**metrics.units(extended.estimates_final), "settled_att_peak_deg": "deg"}
    for name, value in metrics.named_arrays(shipped.metrics).items():  # the shipped scores are untouched
        np.testing.assert_array_equal(metrics.named_arrays(extended)[name], value, err_msg=name)
    settled = np.asarray(shipped.trajectory.t) >= config.settle_time - 1e-12
    expected = np.rad2deg(np.max(np.asarray(shipped.trajectory.att_err)[settled]))
    np.testing.assert_allclose(extended.settled_att_peak_deg, expected, rtol=1e-15)
    assert 0.0 < expected < float(shipped.metrics.att_max_deg)  # settling shows: not the whole run's peak


def _samples(trajectory):
    """The metrics Sample of each logged step (every step), from the Trajectory."""
    tr = jax.tree.map(np.asarray, trajectory)
    vec = lambda a: Vector3(*(jnp.asarray(a[..., i]) for i in range(3)))
    for k in range(len(tr.t)):
        pos_err = vec(tr.pos[k] - tr.pos_des[k])
        yield metrics.Sample(
            jnp.int32(k),
            pos_err,
            jnp.asarray(tr.att_err[k]),
            jnp.asarray(tr.thrust[k]),
            vec(tr.torque[k]),
            vec(tr.surface[k]),
            jnp.asarray(tr.guard[k]),
            norm(vec(tr.vel[k])),
            norm(vec(tr.omega[k])),
            jnp.asarray(tr.saturated[k]),
            None,  # the paper's vehicle has no rotor model (tests/test_rotor_margin.py has one)
        )


FAMILIES = (
    metrics.position,
    metrics.attitude,
    metrics.thrust,
    metrics.torque,
    metrics.chattering,
    metrics.guard,
    metrics.peaks,
    metrics.saturation,
    metrics.rotor,
)


def test_the_shipped_chain_equals_its_metrics_one_by_one(short):
    config, run = short
    result = run(metrics.SHIPPED)
    assert not bool(result.metrics.diverged)
    window = config.window
    samples = list(_samples(result.trajectory))
    assert len(samples) == window.n_steps
    valid = jnp.asarray(True)
    one_by_one = {}
    for family in FAMILIES:  # each metric alone, step by step, outside the scan
        acc = metrics.init(family, jnp.float64)
        for sample in samples:
            acc = metrics.accumulate(family, acc, sample, window, valid)
        one_by_one.update(family.finalize(acc.state, acc.counts, window)._asdict())
    chained = result.metrics._asdict()
    assert tuple(one_by_one) == metrics.Metrics._fields[:-3]
    for name, value in one_by_one.items():
        np.testing.assert_allclose(np.asarray(chained[name]), np.asarray(value), rtol=1e-14, atol=0, err_msg=name)
    # the accumulation reads the window: the window's RMS is not the run's
    assert float(result.metrics.pos_rms_window) != pytest.approx(float(result.metrics.pos_rms), rel=1e-3)
