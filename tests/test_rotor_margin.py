"""The rotor-speed margin: ``rotor_ratio_peak`` and ``rotor_ratio_pmean`` equal a NumPy computation
from the logged rotor speeds (0 without a rotor model), the objective's ``rotor_margin`` term is
its barrier, and the term's gradient with respect to a gain, on a short run of the ``lee434``
training law, is nonzero and equals central differences."""

import dataclasses
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad.config import scenario, tune_plan
from jaxquad.controllers import gains as gain_paths
from jaxquad.sim import metrics
from jaxquad.sim.rollout import rollout
from jaxquad.studies import tuning as tune

LEE434_TUNE = str(Path(__file__).parents[1] / "tuning" / "lee434" / "tune.toml")
HORIZON = ["integration.duration=0.5", "metrics.window=0.5", "metrics.settle_time=0.25"]


def _run(setup, **changes):
    config = dataclasses.replace(setup.config, **changes)
    return rollout(setup.controller, config, setup.gains, setup.plant, setup.reference, setup.x0)


def test_the_margin_is_computed_from_the_logged_rotor_speeds():
    setup = scenario.build(scenario.load(["lee434"], HORIZON), jnp.float64)
    result = _run(setup, log_every=1)
    speeds = np.asarray(result.trajectory.rotor_speed)  # (R, 4) [rad/s], every step logged
    low, high = float(setup.plant.rotors.speed_min), float(setup.plant.rotors.speed_max)
    ratio = np.abs(2.0 * speeds - (high + low)) / (high - low)
    assert speeds.shape == (setup.config.n_steps, 4) and not bool(result.metrics.diverged)
    np.testing.assert_allclose(result.metrics.rotor_ratio_peak, ratio.max(), rtol=1e-15, atol=0.0)
    np.testing.assert_allclose(result.metrics.rotor_ratio_pmean, np.mean(ratio**8) ** 0.125, rtol=1e-14, atol=0.0)
    # hover (652.5 of [0, 925] rad/s) is 0.41; the start's errors push a rotor further
    assert 0.41 < float(result.metrics.rotor_ratio_pmean) < float(result.metrics.rotor_ratio_peak) < 1.0


def test_without_a_rotor_model_the_margin_and_its_gradient_are_zero(paper_setup):
    result = _run(paper_setup, duration=0.1, metrics_window=0.1, settle_time=0.05, log_every=0)
    assert float(result.metrics.rotor_ratio_peak) == 0.0 and float(result.metrics.rotor_ratio_pmean) == 0.0
    window = paper_setup.config.window
    pmean = lambda total: metrics.rotor.finalize((0.0, total), metrics.Counts(10.0, 10.0), window).rotor_ratio_pmean
    assert float(jax.grad(pmean)(jnp.asarray(0.0))) == 0.0  # the 8th root's gradient at 0 is 0, not inf


def test_the_rotor_margin_term_is_its_barrier():
    fields = {name: jnp.zeros(2) for name in metrics.Metrics._fields}
    fields.update(
        torque_rms=jnp.zeros((2, 3)),
        torque_variation_rate=jnp.zeros((2, 3)),
        rotor_ratio_pmean=jnp.asarray([0.8, 0.3]),
        diverged=jnp.asarray([False, False]),
    )
    objective = tune.Objective(position=0.0, attitude=0.0, effort=0.0, rotor_margin=2.0, rotor_onset=0.5)
    # (0.8 − 0.5)² / (1 − 0.5)² = 0.36; 0.3 is below the onset
    np.testing.assert_allclose(tune.sample_costs(metrics.Metrics(**fields), objective), [0.72, 0.0], rtol=1e-15)
    with pytest.raises(tune.TuneError, match=r"rotor_onset = 1\.0"):
        tune.check_objective(dataclasses.replace(objective, rotor_onset=1.0))


def test_the_rotor_margin_gradient_matches_central_differences():
    """The lee434 study's rotor-margin term alone (its weight and onset, every other weight 0), on
    0.5 s of its training law (tanh switching, smooth guard, 2 ms step), by reverse mode against a
    central difference in μ1 and in γ1."""
    study = scenario.load(["lee434", LEE434_TUNE], HORIZON)
    setup = scenario.build(tune_plan.training_scenario(study), jnp.float64)
    given = tune_plan.objective_of(study)
    assert given.limits == 0.0 and given.rotor_margin > 0.0  # the study's objective has no count term
    objective = tune.Objective(
        position=0.0,
        attitude=0.0,
        effort=0.0,
        barrier=0.0,
        divergence=0.0,
        rotor_margin=given.rotor_margin,
        rotor_onset=given.rotor_onset,
    )
    config = dataclasses.replace(setup.config, log_every=0)
    paths = [gain_paths.parse(setup.gains, name) for name in ("mu1", "gamma1")]

    def cost(params):
        gains = setup.gains
        for path, value in zip(paths, params):
            gains = gain_paths.replace(gains, path, value)
        run = rollout(setup.controller, config, gains, setup.plant, setup.reference, setup.x0).metrics
        return tune.sample_costs(run, objective)

    params = jnp.stack([gain_paths.get(setup.gains, path) for path in paths])
    value, grad = jax.jit(jax.value_and_grad(cost))(params)
    steps = 1e-5 * np.abs(np.asarray(params))
    perturbations = jnp.asarray(np.concatenate([np.diag(steps), -np.diag(steps)]))
    values = np.asarray(jax.jit(jax.vmap(cost))(params + perturbations))
    central = (values[:2] - values[2:]) / (2.0 * steps)
    assert float(value) > 0.0 and np.all(np.abs(np.asarray(grad)) > 1e-4)
    np.testing.assert_allclose(np.asarray(grad), central, rtol=1e-6, atol=0.0)
