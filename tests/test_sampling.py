"""Monte Carlo sampling: reproducible keys, each distribution's law, what a drawn value changes.

Bad distributions are among the bad inputs of test_scenario.py."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad.config import dispersion, scenario, schema
from jaxquad.math import quaternion as quat
from jaxquad.sim import blocks
from jaxquad.studies import sampling

DISPERSED = [
    "montecarlo.truth.mass.amplitude={ kind = 'uniform', low = 0.1, high = 0.3 }",
    "montecarlo.truth.inertia.phase={ kind = 'normal', mean = 0.0, std = 1.0, low = -1.5, high = [1.5, 2.0, 2.5] }",
    "montecarlo.truth.mass.walk_sigma={ kind = 'uniform', low = 0.0, high = 0.02 }",
    "montecarlo.initial.position={ kind = 'normal', mean = 0.0, std = 0.5 }",
    "montecarlo.initial.attitude_deg={ kind = 'uniform', low = 0.0, high = 30.0 }",
    "montecarlo.controller.attitude.mu1={ kind = 'choice', values = [2.0, 10.0], weights = [1.0, 3.0] }",
    "montecarlo.controller.attitude.lambda={ kind = 'uniform', low = 0.1, high = 0.3 }",
]


@functools.cache
def _setup(kind):
    """The default scenario flown by ``kind`` (the [montecarlo] section does not change it)."""
    return scenario.build(scenario.load(overrides=[f"controller.kind='{kind}'"]), jnp.float64)


def _draw(items, indices, seed=0, kind="qabc_qasmc"):
    doc = scenario.load(overrides=[f"controller.kind='{kind}'", *items])
    setup = _setup(kind)
    nominal = sampling.Sample(setup.gains, setup.plant, setup.x0)
    batch, drawn = sampling.draw(
        jax.random.key(seed),
        dispersion.dispersions(doc, setup.gains),
        nominal,
        np.asarray(indices),
        setup.config.duration,
    )
    return setup, batch, {k: np.asarray(v) for k, v in drawn.items()}


@pytest.fixture(scope="module")
def large():
    return _draw(DISPERSED, np.arange(2000))


def test_a_sample_depends_only_on_seed_and_index():
    _, whole, drawn = _draw(DISPERSED, np.arange(8))
    _, part, drawn_part = _draw(DISPERSED, np.arange(3, 6))
    for a, b in zip(jax.tree.leaves((whole, drawn)), jax.tree.leaves((part, drawn_part))):
        np.testing.assert_array_equal(np.asarray(a)[3:6], np.asarray(b))
    _, _, other_seed = _draw(DISPERSED, np.arange(8), seed=1)
    assert not np.array_equal(other_seed["truth.mass.amplitude"], drawn["truth.mass.amplitude"])


def test_adding_a_distribution_leaves_the_other_draws_unchanged():
    _, _, fewer = _draw(DISPERSED[:2] + DISPERSED[3:5], np.arange(16))  # all of the scenario's own, set here
    _, _, more = _draw(DISPERSED, np.arange(16))
    for name in fewer:
        np.testing.assert_array_equal(fewer[name], more[name])


def test_each_distribution_follows_its_law(large):
    _, _, drawn = large
    amplitude = drawn["truth.mass.amplitude"]
    assert amplitude.min() >= 0.1 and amplitude.max() < 0.3
    assert abs(amplitude.mean() - 0.2) < 0.005 and abs(amplitude.std() - 0.2 / np.sqrt(12)) < 0.003
    phase = drawn["truth.inertia.phase"]
    assert phase.shape == (2000, 3)
    assert np.all(phase >= -1.5) and np.all(phase <= [1.5, 2.0, 2.5])
    assert np.abs(phase.min(axis=0) + 1.5).max() < 0.02  # the truncation is reached
    offset = drawn["initial.position"]  # untruncated normal, per component
    np.testing.assert_allclose(offset.std(axis=0), 0.5, rtol=0.06)
    np.testing.assert_allclose(offset.mean(axis=0), 0.0, atol=0.04)
    assert abs(np.corrcoef(offset[:, 0], offset[:, 1])[0, 1]) < 0.08
    mu1 = drawn["controller.attitude.mu1"]
    assert set(np.unique(mu1)) == {2.0, 10.0}
    assert abs(np.mean(mu1 == 2.0) - 0.25) < 0.03


def test_attitude_is_turned_by_the_drawn_angle_about_a_uniform_axis(large):
    setup, batch, drawn = large
    axis = drawn[sampling.ATTITUDE_AXIS]
    np.testing.assert_allclose(np.linalg.norm(axis, axis=1), 1.0, rtol=1e-14)
    np.testing.assert_allclose(axis.mean(axis=0), 0.0, atol=0.05)
    np.testing.assert_allclose((axis**2).mean(axis=0), 1.0 / 3.0, atol=0.03)
    turn = quat.multiply(quat.conjugate(setup.x0.quat), batch.x0.quat)
    np.testing.assert_allclose(np.degrees(quat.angle(turn)), drawn["initial.attitude_deg"], atol=1e-9)
    vector = np.asarray(turn.vector.stack())
    np.testing.assert_allclose(vector / np.linalg.norm(vector, axis=1, keepdims=True), axis, atol=1e-9)


def test_drawn_values_replace_truth_and_gains_and_offset_the_initial_state(large):
    setup, batch, drawn = large
    truth = batch.plant.truth
    np.testing.assert_array_equal(truth.mass.amplitude, drawn["truth.mass.amplitude"])
    np.testing.assert_array_equal(truth.mass.frequency, 0.5)  # the scenario's, not dispersed
    np.testing.assert_array_equal(np.stack([s.phase for s in truth.inertia], -1), drawn["truth.inertia.phase"])
    np.testing.assert_array_equal(np.stack([s.amplitude for s in truth.inertia], -1), 0.2)
    np.testing.assert_allclose(batch.x0.pos.stack(), setup.x0.pos.stack() + drawn["initial.position"], rtol=1e-15)
    np.testing.assert_array_equal(batch.x0.vel.stack(), np.broadcast_to(setup.x0.vel.stack(), (2000, 3)))
    np.testing.assert_array_equal(batch.gains.attitude.mu1, drawn["controller.attitude.mu1"])
    np.testing.assert_array_equal(batch.gains.attitude.lam, drawn["controller.attitude.lambda"])
    np.testing.assert_array_equal(batch.gains.attitude.gamma1, 10.0)
    np.testing.assert_array_equal(batch.plant.vehicle.mass, 3.5)


def test_a_drawn_walk_intensity_draws_a_new_walk_per_sample(large):
    _, batch, drawn = large
    walk = np.asarray(batch.plant.truth.mass.series_amplitude)  # (N, K)
    sigma = drawn["truth.mass.walk_sigma"]
    assert walk.shape == (2000, 16) and not np.array_equal(walk[0], walk[1])
    k = np.arange(1, 17) - 0.5
    z = walk * k * np.pi / (sigma[:, None] * np.sqrt(2.0 * 100.0))  # the standard normals behind each walk
    np.testing.assert_allclose(z.std(), 1.0, rtol=0.02)
    assert all(s.series_amplitude.shape == (2000, 0) for s in batch.plant.truth.inertia)


def test_every_dispersed_parameter_reaches_the_sample():
    """Each parameter of schema.DISPERSED, given a distribution, changes its own leaf of the sample
    (a gain: with a controller.kind that has it)."""
    kinds = {section: kind for kind, sections in schema.LAW_SECTIONS.items() for section in sections}
    for group, parameters in schema.DISPERSED.items():
        kind = kinds.get(group, "qabc_qasmc")
        for name, key in parameters.items():
            low = 0.5 if key.high is not None and key.high < 2 else 1.5 if key.low is not None and key.low >= 0 else 0.5
            item = f"montecarlo.{group}.{name}={{ kind = 'uniform', low = {low}, high = {low + 0.2} }}"
            _, batch, drawn = _draw([item], np.arange(2), kind=kind)
            _, plain, _ = _draw([], np.arange(2), kind=kind)
            changed = [
                a
                for a, b in zip(jax.tree.leaves(batch), jax.tree.leaves(plain))
                if not np.array_equal(np.asarray(a), np.asarray(b))
            ]
            assert changed, f"{group}.{name} changed nothing"
            assert f"{group}.{name}" in drawn


def test_the_axes_tree_marks_the_leaves_that_differ_between_samples():
    """``sampling.axes`` is 0 on a leaf where, and only where, drawn samples hold different values (and
    the batch runs with it: ``blocks.leaf_axes`` reads one axis per leaf of the drawn Sample): for each
    dispersion of DISPERSED alone (a random walk among them), for all of them, for none, and for
    sensor errors (every sample its own key) and gusts, with and without the others."""
    gusts = ["montecarlo.disturbance.force.gust_sigma={ kind = 'uniform', low = 0.1, high = 0.5 }"]
    for overrides in ([], ["sensors.position_sigma=0.05"]):
        doc = scenario.load(overrides=["controller.kind='qabc_qasmc'", *overrides, *DISPERSED, *gusts])
        setup = scenario.build(doc, jnp.float64)
        nominal = sampling.Sample(setup.gains, setup.plant, setup.x0)
        every = dispersion.dispersions(doc, setup.gains)
        for dispersions in [(d,) for d in every] + [every, ()]:
            batch, _ = sampling.draw(jax.random.key(3), dispersions, nominal, np.arange(4), 30.0)
            differ = [
                0 if np.any(np.asarray(leaf) != np.asarray(leaf)[:1]) else None for leaf in jax.tree.leaves(batch)
            ]
            axes = sampling.axes(dispersions, nominal, 30.0)
            assert blocks.leaf_axes(axes, batch) == differ, (overrides, dispersions)
            assert (0 in differ) == bool(dispersions or overrides), (overrides, dispersions)


def test_typed_dispersions_draw_what_the_scenario_file_draws():
    """Dispersions built in Python (a parameter by name, a gain by its path) equal the scenario's."""
    doc = scenario.load(overrides=DISPERSED)
    setup = _setup("qabc_qasmc")
    typed = (
        sampling.parameter("truth.mass.amplitude", sampling.Uniform(0.1, 0.3)),
        sampling.parameter("truth.inertia.phase", sampling.Normal(0.0, 1.0, -1.5, (1.5, 2.0, 2.5))),
        sampling.parameter("truth.mass.walk_sigma", sampling.Uniform(0.0, 0.02)),
        sampling.parameter("initial.position", sampling.Normal(0.0, 0.5)),
        sampling.parameter("initial.attitude_deg", sampling.Uniform(0.0, 30.0)),
        sampling.gain(setup.gains, "attitude.mu1", sampling.Choice([2.0, 10.0], [1.0, 3.0]), "controller.attitude.mu1"),
        sampling.gain(setup.gains, "lam", sampling.Uniform(0.1, 0.3), "controller.attitude.lambda"),
    )
    by_name = lambda dispersions: sorted(dispersions, key=lambda d: d.name)
    assert by_name(typed) == by_name(dispersion.dispersions(doc, setup.gains))
    assert typed[-1].gain == ("attitude", "lam") and typed[1].shape == (3,)
    assert sampling.gain(setup.gains, "mu1", sampling.Uniform(1.0, 2.0)).name == "gains.attitude.mu1"


def test_the_parameters_are_those_of_the_scenario_schema():
    from_schema = {
        f"{group}.{name}": (3,) if key.type == "vec3" else ()
        for group, parameters in schema.DISPERSED.items()
        if not group.startswith("controller.")
        for name, key in parameters.items()
    }
    assert from_schema == sampling.PARAMETERS


@pytest.mark.parametrize(
    "make, message",
    [
        (
            lambda g: sampling.parameter("truth.mas.amplitude", sampling.Uniform(0.1, 0.2)),
            r"^parameter 'truth.mas.amplitude': expected one of truth.mass.amplitude, ",
        ),
        (
            lambda g: sampling.parameter("initial.position", sampling.Uniform(0.0, (1.0, 2.0))),
            r"^initial.position.high = \(1.0, 2.0\): expected a number or 3 numbers$",
        ),
        (
            lambda g: sampling.parameter("truth.mass.amplitude", sampling.Uniform(0.3, 0.1)),
            r"^truth.mass.amplitude.high = 0.1: expected >= truth.mass.amplitude.low = 0.3 in every component$",
        ),
        (
            lambda g: sampling.parameter("initial.omega", sampling.Normal(0.0, 0.0)),
            r"^initial.omega = Normal\(.*\): expected std > 0 and high > low in every component$",
        ),
        (
            lambda g: sampling.gain(g, "mu1", sampling.Choice([1.0, 2.0], [0.0, 0.0])),
            r"^gains.attitude.mu1.weights = \(0.0, 0.0\): expected 2 numbers >= 0, one per value, not all zero$",
        ),
        (lambda g: sampling.gain(g, "k_R", sampling.Uniform(1.0, 2.0)), r"^gain 'k_R' names no gain; accepted: "),
    ],
)
def test_bad_dispersions_are_one_line_errors_naming_them(make, message):
    with pytest.raises(sampling.DispersionError, match=message):
        make(_setup("qabc_qasmc").gains)
