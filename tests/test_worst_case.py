"""Worst-case search: the knot signal against an independent evaluation, the box and its bound, the
scenario written back against the search's own cost, the gradient against central differences,
batched against one-by-one scores, and a resumed search against an uninterrupted one."""

import dataclasses
import pickle

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq
from jaxquad.config import scenario as scenario_lib
from jaxquad.config import surrogate
from jaxquad.config import worst_case_plan as plan_lib
from jaxquad.plant import signals
from jaxquad.sim.rollout import Simulator
from jaxquad.studies import worst_case as wc

# 1 s at 10 ms, every channel searched with 4 knots: quick to compile and to fly.
SHORT = {
    "worst_case.horizon": 1.0,
    "worst_case.knots": 4,
    "worst_case.budget": 0.0,
    "worst_case.iterations": 3,
    "worst_case.restarts": 2,
    "worst_case.batch": 4,
    "worst_case.bounds.inertia": 0.2,
    "worst_case.bounds.torque": 0.5,
    "metrics.window": 0.5,
    "metrics.settle_time": 0.5,
}


def _smoothstep_path(values, start, spacing, t):
    """The knots' path, written independently: find the interval by search, then 3s² − 2s³."""
    times = start + spacing * np.arange(len(values))
    if t <= times[0]:
        return values[0]
    if t >= times[-1]:
        return values[-1]
    i = int(np.searchsorted(times, t, side="right")) - 1
    s = (t - times[i]) / spacing
    return values[i] + (values[i + 1] - values[i]) * (3 * s**2 - 2 * s**3)


def test_knots_match_an_independent_evaluation_and_stay_in_their_box():
    rng = np.random.default_rng(0)
    values = rng.uniform(-1.0, 1.0, 9)
    signal = signals.knots(values, 2.0, 6.0)
    times = np.concatenate([rng.uniform(0.0, 8.0, 200), 2.0 + 0.5 * np.arange(9)])
    got = np.array([float(signals.value(signal, jnp.float64(t))) for t in times])
    want = np.array([_smoothstep_path(values, 2.0, 0.5, t) for t in times])
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-15)
    assert np.all(np.abs(got) <= np.max(np.abs(values)))
    # C1: the slope is 0 at every knot and continuous across it
    slope = jax.vmap(jax.grad(lambda t: signals.value(signal, t)))
    at_knots = slope(jnp.asarray(2.0 + 0.5 * np.arange(1, 8)))
    np.testing.assert_allclose(np.asarray(at_knots), 0.0, atol=1e-12)


def test_knots_add_to_the_other_terms_of_a_signal():
    base = signals.sinusoid(0.2, 0.5, 0.3)
    assert base.knot_values.shape == (0,)
    knotted = base._replace(
        knot_values=jnp.asarray([0.1, -0.1]), knot_start=jnp.float64(0.0), knot_spacing=jnp.float64(2.0)
    )
    t = jnp.float64(1.7)
    expected = float(signals.value(base, t)) + _smoothstep_path(np.array([0.1, -0.1]), 0.0, 2.0, 1.7)
    assert abs(float(signals.value(knotted, t)) - expected) < 1e-15


@pytest.fixture(scope="module")
def plan():
    return plan_lib.plan(jq.load().with_(SHORT), jnp.float64)


def test_the_box_is_made_absolute_with_the_nominal_vehicle(plan):
    box, vehicle = plan.problem.box, jq.load().vehicle
    assert box.channels == ("mass", "inertia", "force", "torque")
    assert box.labels()[:2] == ["mass", "inertia.x"] and box.dims == 10 * 4
    weight = vehicle.mass * vehicle.gravity
    np.testing.assert_allclose(
        box.bound, [0.2, 0.2, 0.2, 0.2, *[0.2 * weight] * 3, *(0.5 * np.asarray(vehicle.inertia))]
    )
    z = wc.uniform(box, jax.random.key(1), 4000, jnp.float64)
    knots = np.asarray(jax.vmap(lambda z: wc.values(box, z))(z)) / np.asarray(box.bound)[:, None]
    assert np.all(np.abs(knots) <= 1.0)
    assert abs(knots.mean()) < 0.01 and abs((knots**2).mean() - 1 / 3) < 0.01  # U(-1, 1): mean 0, variance 1/3


def test_the_smooth_surrogate_changes_the_switching_law_and_guard_only():
    scenario = jq.load()
    smooth = surrogate.smooth(scenario)
    assert (smooth.controller.attitude.switching, smooth.controller.position.guard) == ("tanh", "smooth")
    assert (scenario.controller.attitude.switching, scenario.controller.position.guard) != ("tanh", "smooth")
    flown = {"controller.attitude.switching": scenario.controller.attitude.switching}
    flown["controller.position.guard"] = scenario.controller.position.guard
    assert dataclasses.replace(smooth.with_(flown), given=scenario.given) == scenario


def test_the_worst_scenario_flies_the_cost_the_search_found(plan):
    found = wc.run(wc.make(plan.problem, plan.settings, jnp.float64), plan.budget)
    assert found.state.iteration == 3 and found.state.evaluations == 3 * 2
    written = plan_lib.worst_scenario(plan.scenario, found)
    assert written.truth.mass.kind == "knots" and written.disturbance.torque.kind == "knots"
    assert written.integration.duration == 1.0 and written.integration.dt == jq.load().integration.dt
    # The same knots through a scenario file, at the search's step: the cost of the search (float64).
    at_search_step = jq.build(written.with_({"integration.dt": plan.search.integration.dt}), "float64")
    run = Simulator(at_search_step.controller, at_search_step.config)
    metrics = run.run(at_search_step.gains, at_search_step.plant, at_search_step.reference, at_search_step.x0).metrics
    assert abs(float(metrics.pos_rms_window) - found.cost) <= 1e-12 * found.cost
    # and it round-trips through its document, as worst.toml does
    assert scenario_lib.validate(written.document()) == written


def test_batched_scores_equal_one_by_one_costs(plan):
    z = wc.uniform(plan.problem.box, jax.random.key(2), 3, jnp.float64)
    batched = wc.scores(plan.problem)(z)
    for i in range(3):
        one = jax.jit(lambda z: wc.cost(plan.problem.flown, plan.problem.box, "pos_rms_window", z))(z[i])
        assert abs(float(one[0]) - float(batched[0][i])) <= 1e-13 * float(one[0])


def test_the_ascent_gradient_matches_central_differences(plan):
    from jaxquad.studies.worst_case.problem import ascent_direction

    problem = plan.problem
    z = wc.uniform(problem.box, jax.random.key(3), 1, jnp.float64)
    value, grad = jax.jit(ascent_direction(problem))(z)
    direction = jax.random.normal(jax.random.key(4), z.shape, jnp.float64)
    smooth = jax.jit(lambda z: wc.cost(problem.smooth, problem.box, "pos_rms_window", z)[0])
    h = 1e-5
    central = (float(smooth(z[0] + h * direction[0])) - float(smooth(z[0] - h * direction[0]))) / (2 * h)
    analytic = float(jnp.sum(grad * direction))
    assert abs(float(value[0]) - float(smooth(z[0]))) <= 1e-13
    assert abs(analytic - central) <= 1e-5 * abs(central) + 1e-9


@pytest.mark.parametrize("method", ["gradient", "sep_cmaes", "mc_uniform"])
def test_a_resumed_search_equals_an_uninterrupted_one(plan, method):
    """A checkpointed State, pickled and restored, continues as the uninterrupted search does (the
    command's resume, in a fresh process, is tests/test_cli_worst_case.py's)."""
    search = wc.make(plan.problem, dataclasses.replace(plan.settings, method=method), jnp.float64)
    whole = wc.run(search, wc.Budget(None, 3))
    kept: list = []
    wc.run(search, wc.Budget(None, 2), checkpoint=kept.append)
    resumed = wc.run(search, wc.Budget(None, 3), pickle.loads(pickle.dumps(kept[-1])))
    assert resumed.cost == whole.cost and np.array_equal(resumed.z, whole.z)
    assert resumed.state.evaluations == whole.state.evaluations
    np.testing.assert_array_equal(resumed.costs(), whole.costs())


def test_a_search_with_nothing_to_search_or_no_end_is_refused_before_anything_is_built():
    none = {f"worst_case.bounds.{name}": 0.0 for name in wc.CHANNELS}
    with pytest.raises(scenario_lib.ScenarioError, match=r"^worst_case.bounds = .*expected a bound > 0"):
        plan_lib.check(jq.load().with_(none))
    endless = {"worst_case.budget": 0.0, "worst_case.iterations": 0}
    with pytest.raises(scenario_lib.ScenarioError, match=r"^worst_case.budget = 0.0: expected"):
        plan_lib.check(jq.load().with_(endless))
    with pytest.raises(scenario_lib.ScenarioError, match=r"worst_case.knots = 1: expected"):
        jq.load().with_({"worst_case.knots": 1})
