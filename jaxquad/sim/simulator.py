"""``Simulator``: jitted single and batched rollouts of one controller and one SimConfig."""

from __future__ import annotations

import jax

from jaxquad.sim import blocks
from jaxquad.sim.config import SimConfig
from jaxquad.sim.time_loop import Result, rollout

__all__ = ["Simulator"]

ARGUMENTS = ("gains", "plant", "ref", "x0")  # the arguments of ``run`` and ``run_batch``, in order


def _axes_of(batch_axes) -> tuple:
    """The axes tree of the arguments named in ``batch_axes`` (0 on those, None on the others)."""
    unknown = set(batch_axes) - set(ARGUMENTS)
    if unknown or not batch_axes:
        raise ValueError(
            f"batch_axes = {sorted(unknown or batch_axes)}: expected one or more of {', '.join(ARGUMENTS)}"
        )
    return tuple(0 if name in batch_axes else None for name in ARGUMENTS)


class Simulator:
    """Jitted rollouts of one controller and one SimConfig, traced once per input structure.

    ``run(gains, plant, ref, x0)`` simulates one sample; ``run_batch`` the same over a batch, with
    ``blocks.batched`` (a ``lax.map`` over blocks of up to 128 samples in float32, 64 in float64, each
    block one ``vmap``). Which leaves carry the leading sample axis is the axes tree ``axes``, a pytree
    prefix of ``(gains, plant, ref, x0)`` with leaves 0 or None (``jax.vmap``'s ``in_axes``: a whole
    argument or any part of it); ``batch_axes`` names whole arguments instead (default: ``plant`` and
    ``x0``) and is used where ``axes`` is None.
    New gains, samples or initial states reuse the compiled code (``compilations``).
    """

    def __init__(self, controller, config: SimConfig, batch_axes=("plant", "x0"), axes=None):
        self.controller = controller
        self.config = config
        self.axes = _axes_of(batch_axes) if axes is None else axes

        def single(gains, plant, ref, x0):
            return rollout(controller, config, gains, plant, ref, x0)

        self._single = jax.jit(single)
        self._batch = jax.jit(blocks.batched(single, self.axes))

    @property
    def compilations(self) -> int:
        """Programs compiled so far for ``run`` and ``run_batch`` together: one per input structure
        (shapes, dtypes, tree structure) seen, read from the jitted functions' caches."""
        return self._single._cache_size() + self._batch._cache_size()  # type: ignore[attr-defined]

    def run(self, gains, plant, ref, x0) -> Result:
        """One sample."""
        return self._single(gains, plant, ref, x0)

    def run_batch(self, gains, plant, ref, x0) -> Result:
        """A batch: a leading sample axis on the leaves that ``axes`` marks 0."""
        return self._batch(gains, plant, ref, x0)
