"""The state of the tuning loop and the protocol of a store that keeps it between runs.

``tune`` saves a Checkpoint every ``Settings.checkpoint_every`` iterations through a
CheckpointStore it is given, and a resumed run loads it back; the store decides where and how it is
kept (``jaxquad.app.tune_study`` keeps one atomic file), so that a resumed run ends with the same
gains, bit for bit, as an uninterrupted one.
"""

from __future__ import annotations

from typing import Any, NamedTuple, Protocol

from jaxquad.studies.tuning.optimizer import StepPoint

__all__ = ["Checkpoint", "CheckpointStore", "LoopState"]


class LoopState(NamedTuple):
    """Everything the loop carries from one iteration to the next: the unconstrained ``params``, the
    optimiser state ``opt_state``, ``best`` the best validated params, ``start`` the StepPoint the
    safeguard may return to, and ``scale`` () the step-size factor."""

    params: Any
    opt_state: Any
    best: Any
    start: StepPoint
    scale: Any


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
        """The checkpoint kept last, its state with the structure and dtypes of ``like``; None if there is none."""
