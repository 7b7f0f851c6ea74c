"""Batches in blocks of lanes: the block rule, and blocks equal one vmap."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad.config import scenario
from jaxquad.math.vector import Vector3
from jaxquad.sim import blocks
from jaxquad.sim.metrics import named_arrays
from jaxquad.sim.rollout import Simulator


@pytest.mark.parametrize(
    "lanes, itemsize, block",
    [
        *[(lanes, 4, block) for lanes, block in [(1, 1), (128, 128), (1024, 128), (1000, 125), (1200, 120)]],
        (2 * 131, 4, 2 * 131),  # its largest divisor up to 128 is 2: one block
        *[(lanes, 8, block) for lanes, block in [(64, 64), (2048, 64), (1000, 50), (96, 48), (2 * 67, 2 * 67)]],
    ],
)
def test_block_lanes_is_the_largest_divisor_up_to_the_limit_or_one_block(lanes, itemsize, block):
    assert blocks.block_lanes(lanes, itemsize) == block


def test_in_blocks_keeps_each_sample_in_its_place():
    # 2 devices' shares of 6 lanes in blocks of 3: every sample's result lands at its own index.
    batch = {"a": jnp.arange(12.0), "b": jnp.arange(24.0).reshape(12, 2)}
    out = blocks.in_blocks(lambda part: part["a"][:, None] * part["b"], batch, 3, devices=2)
    np.testing.assert_array_equal(out, np.arange(12.0)[:, None] * np.arange(24.0).reshape(12, 2))


@pytest.mark.parametrize("bytes_per_array", [4 * 8, blocks.BLOCK_BYTES])  # 3 blocks of 4 lanes, one block
def test_batched_equals_vmap_with_its_axes_tree_and_passes_none_leaves_unbatched(bytes_per_array, monkeypatch):
    """``blocks.batched(fun, in_axes)`` gives ``jax.vmap(fun, in_axes)``'s values, sample by sample, for
    an axes tree that batches part of an argument; a None leaf reaches ``fun`` whole (no sample axis)."""
    monkeypatch.setattr(blocks, "BLOCK_BYTES", bytes_per_array)
    seen = []

    def fun(scale, params):
        seen.append(jnp.shape(params["table"]))
        return {"y": scale * params["table"] + params["offset"], "n": jnp.sum(params["table"]) * scale}

    scale = jnp.arange(12.0)
    params = {"table": jnp.arange(5.0), "offset": jnp.arange(12.0) ** 2}
    in_axes = (0, {"table": None, "offset": 0})
    out = blocks.batched(fun, in_axes)(scale, params)
    expected = jax.vmap(fun, in_axes=in_axes)(scale, params)
    for name in expected:
        np.testing.assert_array_equal(out[name], expected[name])
    assert set(seen) == {(5,)}
    assert blocks.leaf_axes(in_axes, (scale, params)) == [0, 0, None]
    with pytest.raises(ValueError, match=r"^in_axes = \(None, None\): expected axis 0 on at least one leaf"):
        blocks.batched(fun, (None, None))(scale, params)


def test_simulator_batch_in_blocks_equals_one_vmap_to_rounding(paper_setup, monkeypatch):
    config = dataclasses.replace(paper_setup.config, duration=0.5, metrics_window=0.25, settle_time=0.25)
    rng = np.random.default_rng(0)
    pos = paper_setup.x0.pos
    x0 = paper_setup.x0._replace(pos=jax.tree.map(lambda a: a + jnp.asarray(rng.uniform(-1, 1, 6)), pos))
    plant = jax.tree.map(lambda a: jnp.broadcast_to(a, (6,) + jnp.shape(a)), paper_setup.plant)
    x0 = jax.tree.map(lambda a: jnp.broadcast_to(a, (6,)) if jnp.ndim(a) == 0 else a, x0)
    whole = Simulator(paper_setup.controller, config).run_batch(paper_setup.gains, plant, paper_setup.reference, x0)
    monkeypatch.setattr(blocks, "BLOCK_BYTES", 3 * 8)  # 2 blocks of 3 float64 lanes
    blocked = Simulator(paper_setup.controller, config).run_batch(paper_setup.gains, plant, paper_setup.reference, x0)
    for name, value in named_arrays(whole.metrics).items():
        np.testing.assert_allclose(named_arrays(blocked.metrics)[name], value, rtol=1e-12, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(blocked.trajectory.pos, whole.trajectory.pos, rtol=1e-12, atol=1e-12)
    assert np.ptp(np.asarray(whole.metrics.pos_rms)) > 1e-3  # the samples differ


def test_simulator_axes_tree_batches_part_of_an_argument(paper_setup):
    """``Simulator(..., axes=...)`` with only the initial position batched (the rest of x0 and the
    whole plant once, unbatched) gives each sample its single run."""
    config = dataclasses.replace(paper_setup.config, duration=0.1, metrics_window=0.05, settle_time=0.05)
    offsets = np.random.default_rng(1).uniform(-1, 1, (3, 3))
    starts = [paper_setup.x0._replace(pos=paper_setup.x0.pos + Vector3.from_array(jnp.asarray(o))) for o in offsets]
    x0 = paper_setup.x0._replace(pos=jax.tree.map(lambda *xs: jnp.stack(xs), *[s.pos for s in starts]))
    axes = (None, None, None, paper_setup.x0._replace(pos=0, vel=None, quat=None, omega=None))
    sim = Simulator(paper_setup.controller, config, axes=axes)
    batch = sim.run_batch(paper_setup.gains, paper_setup.plant, paper_setup.reference, x0)
    for i, start in enumerate(starts):
        single = sim.run(paper_setup.gains, paper_setup.plant, paper_setup.reference, start)
        for name, value in named_arrays(single.metrics).items():
            np.testing.assert_allclose(
                named_arrays(batch.metrics)[name][i], value, rtol=1e-12, atol=1e-12, err_msg=name
            )
    assert np.ptp(np.asarray(batch.metrics.pos_rms)) > 1e-3  # the samples differ


@pytest.mark.parametrize("bytes_per_array, hoisted", [(blocks.BLOCK_BYTES, True), (4 * blocks.BLOCK_BYTES, False)])
def test_a_block_of_the_default_scenario_compiles_its_time_loop_as_one_kernel(bytes_per_array, hoisted, monkeypatch):
    """Under ``sim.xla_flags`` (in force in this process) XLA:CPU compiles the time loop of a block of
    ``BLOCK_BYTES`` arrays (128 float32 lanes) into one small call, and that of a block 4x as wide not,
    so the block's size is what lets its loop be hoisted (the check can fail)."""
    monkeypatch.setattr(blocks, "BLOCK_BYTES", bytes_per_array)
    doc = scenario.load(overrides=["integration.duration=0.01", "metrics.window=0.01", "metrics.settle_time=0"])
    setup = scenario.build(doc, jnp.float32)
    config = dataclasses.replace(setup.config, log_every=0)
    lanes = 2 * bytes_per_array // 4  # two blocks
    x0 = jax.tree.map(lambda a: jnp.broadcast_to(a, (lanes,) + jnp.shape(a)), setup.x0)
    plant = jax.tree.map(lambda a: jnp.broadcast_to(a, (lanes,) + jnp.shape(a)), setup.plant)
    simulator = Simulator(setup.controller, config)
    compiled = simulator._batch.lower(setup.gains, plant, setup.reference, x0).compile().as_text()
    assert ('xla_cpu_small_call="true"' in compiled) == hoisted
