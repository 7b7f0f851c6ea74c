"""The settings of a worst-case search (``[worst_case]``), their defaults written once, here."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Settings"]


@dataclass(frozen=True)
class Settings:
    """Settings of ``methods.search``.

    Attributes:
        method: one of ``methods.METHODS``.
        restarts: R points the gradient ascends at once (batched).
        learning_rate: Adam's step in z [rad].
        sigma: CMA-ES's initial step size in z [rad].
        batch: candidates per Monte Carlo batch.
        seed: PRNG seed of the starting points, of CMA-ES and of the Monte Carlo draws.
    """

    method: str = "gradient"
    restarts: int = 8
    learning_rate: float = 0.2
    sigma: float = 0.5
    batch: int = 64
    seed: int = 0
