"""Each printed-paper variant (docs/paper-deviations.md) runs and shows its documented outcome."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad.config import scenario
from jaxquad.sim.metrics import named_arrays
from jaxquad.sim.rollout import Simulator

HORIZON = 30.0  # [s]; metrics over the last 10 s


def _run(overrides, duration=HORIZON, window=10.0, log_every=0):
    setup = scenario.build(scenario.load(overrides=overrides), jnp.float64)
    config = dataclasses.replace(
        setup.config, duration=duration, metrics_window=window, settle_time=min(20.0, duration), log_every=log_every
    )
    return Simulator(setup.controller, config).run(setup.gains, setup.plant, setup.reference, setup.x0)


@pytest.fixture(scope="module")
def corrected():
    return _run([]).metrics


@pytest.mark.parametrize(
    "override, listed_time",
    [
        ("controller.position.attitude_command='paper'", 0.59),  # eq23/24: positive feedback
        ("controller.attitude.surface='paper'", 1.0),  # eq25-34, ad1
    ],
)
def test_diverging_variants_are_flagged_near_the_listed_time(override, listed_time):
    result = _run([override], duration=3.0, window=1.0, log_every=1)
    m, traj = result.metrics, result.trajectory
    assert bool(m.diverged)
    assert abs(float(m.diverge_time) - listed_time) <= 0.2, float(m.diverge_time)
    before = np.asarray(traj.t) < float(m.diverge_time)
    for name, values in named_arrays(traj).items():
        assert np.all(np.isfinite(values[before])), name
    assert np.all(np.isnan(np.asarray(traj.pos)[~before][1:]))  # after the flag: NaN, not garbage


def test_eq19_outer_law_is_stable(corrected):
    """eq19 lacks the backstepping cross terms but is still stable here (ψ̂ > θ + 1/(4θ))."""
    m = _run(["controller.position.law='paper'"]).metrics
    assert not bool(m.diverged)
    assert float(m.pos_rms_window) < 2.0 * float(corrected.pos_rms_window)
    assert float(m.att_max_window_deg) < 1.0


def test_eq33_jump_converges_with_a_larger_attitude_error(corrected):
    m = _run(["controller.attitude.rho_patch='paper'"]).metrics
    assert not bool(m.diverged)
    ratio = float(m.att_rms_window_deg) / float(corrected.att_rms_window_deg)
    assert ratio > 3.0, ratio


def test_sign_switching_tracks_as_well_but_chatters(corrected):
    m = _run(["controller.attitude.switching='sign'"]).metrics
    assert not bool(m.diverged)
    np.testing.assert_allclose(float(m.pos_rms_window), float(corrected.pos_rms_window), rtol=0.05)
    assert 100.0 <= float(m.surface_flip_rate) <= 200.0, float(m.surface_flip_rate)
    assert float(corrected.surface_flip_rate) < 10.0
    assert np.all(np.asarray(m.torque_variation_rate) > 10 * np.asarray(corrected.torque_variation_rate))
