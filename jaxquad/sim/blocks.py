"""Batches run as blocks of lanes: a ``lax.map`` over blocks, each block one ``vmap``.

A batched rollout is a sequence of some 650 kernels per step, each element-wise over the batch. One
``vmap`` over thousands of samples makes every array of a step as long as the batch (8 KiB at 2048
float32 lanes), so each kernel streams the arrays it reads and writes through a 32 KiB L1 and a
512 KiB L2 cache per core. Run as a ``lax.map`` over blocks of at most ``LANES_PER_BLOCK`` lanes,
the same kernels work on arrays that stay in the cache. Each lane computes what it computes in one
``vmap``; only the width that XLA vectorises over changes, which can move the last bit.

``in_blocks`` also keeps a sharded batch's devices apart: the leading axis is first split into the
``devices`` shares that a sharding over that many devices gives each device, and each share is
mapped over its own blocks.
"""

from __future__ import annotations

from collections.abc import Callable

import jax

__all__ = ["LANES_PER_BLOCK", "block_lanes", "in_blocks"]

# The most lanes of one block. Timed in turn in one process (float32, the default scenario, 2 devices,
# docs/performance.md): blocks of 512 ran a device's 2048 lanes 1.14-1.17x and its 8192 lanes
# 1.41-1.58x as fast as one vmap over them (the same bits there); 256 and 1024 gained less.
LANES_PER_BLOCK = 512


def block_lanes(lanes: int) -> int:
    """Lanes of one block of ``lanes`` samples: the largest divisor of ``lanes`` that is at most
    ``LANES_PER_BLOCK``, or ``lanes`` (one block) where that divisor is below half of it."""
    if lanes <= LANES_PER_BLOCK:
        return lanes
    divisor = max(d for d in range(1, LANES_PER_BLOCK + 1) if lanes % d == 0)
    return divisor if 2 * divisor >= LANES_PER_BLOCK else lanes


def in_blocks(batched: Callable, batch, block: int, devices: int = 1):
    """``batched(batch)`` evaluated in blocks of ``block`` lanes (module docstring).

    Args:
        batched: maps a pytree whose leaves have a leading (sample) axis of ``block`` lanes to a pytree
            of such leaves.
        batch: a pytree of arrays with one leading axis of N samples.
        block: lanes of a block (``block_lanes`` of a device's N / ``devices``), dividing N / ``devices``.
        devices: the shares the leading axis is split into first (the devices of a sharding).

    Returns:
        ``batched``'s pytree with leaves of leading axis N, in sample order.
    """
    size = jax.tree.leaves(batch)[0].shape[0]
    split = lambda a: a.reshape((devices, size // (devices * block), block) + a.shape[1:])
    out = jax.vmap(lambda share: jax.lax.map(batched, share))(jax.tree.map(split, batch))
    return jax.tree.map(lambda a: a.reshape((size,) + a.shape[3:]), out)
