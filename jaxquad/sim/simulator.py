"""``Simulator``: jitted single and batched rollouts of one controller and one SimConfig."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxquad.sim import blocks
from jaxquad.sim.config import SimConfig
from jaxquad.sim.time_loop import Result, rollout

__all__ = ["Simulator"]


class Simulator:
    """Jitted rollouts of one controller and one SimConfig, traced once per input structure.

    ``run(gains, plant, ref, x0)`` simulates one sample; ``run_batch`` the same with a leading
    sample axis on the arguments named in ``batch_axes`` (default: ``plant`` and ``x0``), as a
    ``lax.map`` over blocks of up to 128 samples in float32 (64 in float64), each block one ``vmap``
    (``jaxquad.sim.blocks``).
    New gains, samples or initial states reuse the compiled code (``compilations``).
    """

    def __init__(self, controller, config: SimConfig, batch_axes=("plant", "x0")):
        self.controller = controller
        self.config = config
        names = ("gains", "plant", "ref", "x0")
        unknown = set(batch_axes) - set(names)
        if unknown or not batch_axes:
            raise ValueError(
                f"batch_axes = {sorted(unknown or batch_axes)}: expected one or more of {', '.join(names)}"
            )
        in_axes = tuple(0 if name in batch_axes else None for name in names)

        def single(gains, plant, ref, x0):
            return rollout(controller, config, gains, plant, ref, x0)

        mapped = [i for i, axis in enumerate(in_axes) if axis == 0]

        def batch(*args):
            def block(part):
                block_args = list(args)
                for i, arg in zip(mapped, part):
                    block_args[i] = arg
                return jax.vmap(single, in_axes=in_axes)(*block_args)

            batched = tuple(args[i] for i in mapped)
            leaves = jax.tree.leaves(batched)
            itemsize = max(leaf.dtype.itemsize for leaf in leaves if jnp.issubdtype(leaf.dtype, jnp.floating))
            return blocks.in_blocks(block, batched, blocks.block_lanes(leaves[0].shape[0], itemsize))

        self._single = jax.jit(single)
        self._batch = jax.jit(batch)

    @property
    def compilations(self) -> int:
        """Programs compiled so far for ``run`` and ``run_batch`` together: one per input structure
        (shapes, dtypes, tree structure) seen, read from the jitted functions' caches."""
        return self._single._cache_size() + self._batch._cache_size()  # type: ignore[attr-defined]

    def run(self, gains, plant, ref, x0) -> Result:
        """One sample."""
        return self._single(gains, plant, ref, x0)

    def run_batch(self, gains, plant, ref, x0) -> Result:
        """A batch: leading axis on the arguments of ``batch_axes``."""
        return self._batch(gains, plant, ref, x0)
