"""Batches in blocks of lanes: the block rule, and blocks equal one vmap."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad.sim import blocks
from jaxquad.sim.metrics import named_arrays
from jaxquad.sim.rollout import Simulator


@pytest.mark.parametrize(
    "lanes, block",
    [(1, 1), (512, 512), (1024, 512), (2048, 512), (1000, 500), (1536, 512), (1200, 400), (2 * 1031, 2 * 1031)],
)
def test_block_lanes_is_the_largest_divisor_up_to_the_limit_or_one_block(lanes, block):
    assert blocks.block_lanes(lanes) == block


def test_in_blocks_keeps_each_sample_in_its_place():
    # 2 devices' shares of 6 lanes in blocks of 3: every sample's result lands at its own index.
    batch = {"a": jnp.arange(12.0), "b": jnp.arange(24.0).reshape(12, 2)}
    out = blocks.in_blocks(lambda part: part["a"][:, None] * part["b"], batch, 3, devices=2)
    np.testing.assert_array_equal(out, np.arange(12.0)[:, None] * np.arange(24.0).reshape(12, 2))


def test_simulator_batch_in_blocks_equals_one_vmap_to_rounding(paper_setup, monkeypatch):
    config = dataclasses.replace(paper_setup.config, duration=0.5, metrics_window=0.25, settle_time=0.25)
    rng = np.random.default_rng(0)
    pos = paper_setup.x0.pos
    x0 = paper_setup.x0._replace(pos=jax.tree.map(lambda a: a + jnp.asarray(rng.uniform(-1, 1, 6)), pos))
    plant = jax.tree.map(lambda a: jnp.broadcast_to(a, (6,) + jnp.shape(a)), paper_setup.plant)
    x0 = jax.tree.map(lambda a: jnp.broadcast_to(a, (6,)) if jnp.ndim(a) == 0 else a, x0)
    whole = Simulator(paper_setup.controller, config).run_batch(paper_setup.gains, plant, paper_setup.reference, x0)
    monkeypatch.setattr(blocks, "LANES_PER_BLOCK", 3)  # 2 blocks of 3
    blocked = Simulator(paper_setup.controller, config).run_batch(paper_setup.gains, plant, paper_setup.reference, x0)
    for name, value in named_arrays(whole.metrics).items():
        np.testing.assert_allclose(named_arrays(blocked.metrics)[name], value, rtol=1e-12, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(blocked.trajectory.pos, whole.trajectory.pos, rtol=1e-12, atol=1e-12)
    assert np.ptp(np.asarray(whole.metrics.pos_rms)) > 1e-3  # the samples differ
