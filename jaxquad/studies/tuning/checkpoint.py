"""The state of the tuning loop and the protocol of a store that keeps it between runs.

``tune`` saves a Checkpoint every ``Settings.checkpoint_every`` iterations through a
CheckpointStore it is given, and a resumed run loads it back; the store decides where and how it is
kept (``jaxquad.app.tune_study`` keeps one atomic file, with a checksum and the fingerprint of the
set-up it belongs to), so that a resumed run ends with the same gains, bit for bit, as an
uninterrupted one, and refuses (TuneError) a checkpoint that is not that run's.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

__all__ = ["Checkpoint", "CheckpointStore", "LoopState"]


class LoopState(NamedTuple):
    """Everything the loop carries from one iteration to the next: ``params`` (K, n) the current
    flat unconstrained iterate of each of K starts (a population method: its best candidate so
    far, K = 1), ``best`` (n,) the best validated one, and ``method`` the method's own state (a
    pytree of arrays: optimiser states, step sizes, a pickled CMA-ES strategy as bytes)."""

    params: Any
    best: Any
    method: Any


class Checkpoint(NamedTuple):
    """The loop after ``iteration`` iterations: its ``state`` (LoopState) and the ``history`` (a list
    of the iterations' records, as ``tune`` returns it)."""

    iteration: int
    state: LoopState
    history: list


class CheckpointStore(Protocol):
    """Where ``tune`` keeps its checkpoints."""

    def save(self, checkpoint: Checkpoint) -> None:
        """Keep ``checkpoint``, replacing the one kept before (atomically: an interrupted save keeps the old one)."""

    def load(self, like: LoopState) -> Checkpoint | None:
        """The checkpoint kept last, its state with the structure and dtypes of ``like``; None if there
        is none; TuneError (one line naming where it is kept and what to do) where the one kept is not
        usable: unreadable, not matching its checksum, of another set-up or not of ``like``'s structure."""
