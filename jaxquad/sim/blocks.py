"""Batches run as blocks of lanes: a ``lax.map`` over blocks, each block one ``vmap``.

A batched rollout is a sequence of some 800 kernels per step, each element-wise over the batch. One
``vmap`` over thousands of samples makes every array of a step as long as the batch (8 KiB at 2048
float32 lanes), so each kernel streams the arrays it reads and writes through a 32 KiB L1 and a
512 KiB L2 cache per core, and XLA:CPU launches each kernel separately in every step. Run as a
``lax.map`` over blocks whose arrays hold at most ``BLOCK_BYTES`` (128 float32 or 64 float64 lanes),
the arrays stay in the cache, and a block's time loop is small enough for XLA:CPU to compile it into
one kernel under ``jaxquad.sim.xla_flags`` (its small-while-loop threshold), with no launches
between steps. Each lane computes what it computes in one ``vmap``; only the width that XLA
vectorises over changes, which can move the last bit.

``batched(fun, in_axes)`` is the one batched runner of the project: ``Simulator.run_batch``, a Monte
Carlo chunk, a comparison's studies and the tuning loss all call it. Its ``in_axes`` is the axes tree
of ``jax.vmap``: a pytree prefix of the arguments whose leaves are 0 (every leaf below has a leading
sample axis) or None (every sample's, passed once, unbatched, so that what depends on it alone is
computed once per block rather than once per lane).

``in_blocks`` also keeps a sharded batch's devices apart: the leading axis is first split into the
``devices`` shares that a sharding over that many devices gives each device, and each share is
mapped over its own blocks. ``report`` names a host function called once per block index (the
progress of a Monte Carlo chunk inside it); it changes no value.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp

__all__ = ["BLOCK_BYTES", "batched", "block_lanes", "in_blocks", "leaf_axes"]

# The most bytes of one array of a block (its lanes times the dtype's size): 128 float32 or 64 float64
# lanes, whose time loop compiles into one kernel and whose arrays stay in the cache (module docstring;
# the timings that chose it: docs/performance.md).
BLOCK_BYTES = 512


def block_lanes(lanes: int, itemsize: int) -> int:
    """Lanes of one block of ``lanes`` samples whose floats take ``itemsize`` bytes: the largest divisor
    of ``lanes`` that is at most ``BLOCK_BYTES // itemsize``, or ``lanes`` (one block) where that
    divisor is below half of it."""
    limit = max(1, BLOCK_BYTES // itemsize)
    if lanes <= limit:
        return lanes
    divisor = max(d for d in range(1, limit + 1) if lanes % d == 0)
    return divisor if 2 * divisor >= limit else lanes


def in_blocks(batched: Callable, batch, block: int, devices: int = 1, report: Callable[[int], None] | None = None):
    """``batched(batch)`` evaluated in blocks of ``block`` lanes (module docstring).

    Args:
        batched: maps a pytree whose leaves have a leading (sample) axis of ``block`` lanes to a pytree
            of such leaves.
        batch: a pytree of arrays with one leading axis of N samples.
        block: lanes of a block (``block_lanes`` of a device's N / ``devices``), dividing N / ``devices``.
        devices: the shares the leading axis is split into first (the devices of a sharding).
        report: a host function called as ``report(b)`` with the index b (0-based, a NumPy integer) of
            the block each share is at, once per block (``jax.debug.callback``; on the first device of
            a sharding); it changes no value.

    Returns:
        ``batched``'s pytree with leaves of leading axis N, in sample order.
    """
    size = jax.tree.leaves(batch)[0].shape[0]
    n_blocks = size // (devices * block)
    split = lambda a: a.reshape((devices, n_blocks, block) + a.shape[1:])

    if report is None:
        share_map = lambda share: jax.lax.map(batched, share)
    else:

        def reported(item):
            jax.debug.callback(report, item[0])
            return batched(item[1])

        # The block indices are made inside the vmap over shares: unbatched, so one callback per block.
        share_map = lambda share: jax.lax.map(reported, (jnp.arange(n_blocks), share))
    out = jax.vmap(share_map)(jax.tree.map(split, batch))
    return jax.tree.map(lambda a: a.reshape((size,) + a.shape[3:]), out)


def _is_none(node) -> bool:
    return node is None


def leaf_axes(in_axes, args) -> list:
    """The axis (0 or None) of each leaf of ``args`` (``jax.tree.leaves`` order) under the axes tree
    ``in_axes``, a pytree prefix of ``args`` with leaves 0 or None; ValueError for another leaf."""
    if any(axis is not None and (isinstance(axis, bool) or axis != 0) for axis in jax.tree.leaves(in_axes)):
        raise ValueError(f"in_axes = {in_axes!r}: expected a pytree prefix of the arguments with leaves 0 or None")
    spread = jax.tree.map(lambda axis, subtree: [axis] * len(jax.tree.leaves(subtree)), in_axes, args, is_leaf=_is_none)
    return [axis for part in jax.tree.leaves(spread, is_leaf=lambda node: isinstance(node, list)) for axis in part]


def batched(
    fun: Callable,
    in_axes,
    devices: int = 1,
    block: int | None = None,
    report: Callable[[int], None] | None = None,
    one_vmap: bool = False,
) -> Callable:
    """``fun`` over a batch of samples in blocks of lanes (module docstring): ``batched(fun, in_axes)(*args)``
    computes what ``jax.vmap(fun, in_axes)(*args)`` computes, sample by sample, as ``in_blocks``.

    Args:
        fun: one sample's function of ``*args``, returning a pytree of arrays.
        in_axes: the axes tree, a tuple with one entry per argument (or one entry for all): a pytree
            prefix of the arguments with leaves 0 (a leading axis of N samples on every leaf below it)
            or None (every sample's value, unbatched); at least one leaf of the arguments has axis 0.
        devices: the shares the sample axis is split into first (``in_blocks``).
        block: lanes of a block; default ``block_lanes`` of N / ``devices`` with the itemsize of the
            widest float among the arguments.
        report: ``in_blocks``'s host function, called once per block index.
        one_vmap: the whole batch as one ``vmap``, without the block map (the tuning loss: a
            ``lax.map`` of one block changes its forward-mode derivative in the last bit).

    Returns:
        ``batched(*args)``: ``fun``'s pytree with a leading axis of N on every leaf, in sample order.
    """

    def run(*args):
        leaves, tree = jax.tree.flatten(args)
        axes = leaf_axes(in_axes, args)
        mapped = [leaf for leaf, axis in zip(leaves, axes) if axis == 0]
        shared = [leaf for leaf, axis in zip(leaves, axes) if axis is None]
        if not mapped:
            raise ValueError(f"in_axes = {in_axes!r}: expected axis 0 on at least one leaf of the arguments")

        def one(part):
            parts, shares = iter(part), iter(shared)
            return fun(*jax.tree.unflatten(tree, [next(parts) if axis == 0 else next(shares) for axis in axes]))

        if one_vmap:
            return jax.vmap(one)(mapped)
        lanes = block
        if lanes is None:
            floats = [jnp.dtype(leaf.dtype).itemsize for leaf in leaves if jnp.issubdtype(leaf.dtype, jnp.floating)]
            lanes = block_lanes(mapped[0].shape[0] // devices, max(floats, default=4))
        return in_blocks(jax.vmap(one), mapped, lanes, devices, report)

    return run
