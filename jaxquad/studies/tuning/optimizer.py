"""The optimiser and its step rules.

optax's ``clip_by_global_norm`` then Adam on a cosine-decayed learning rate; the switching layer φ
of the training runs optionally annealed over the iterations; and an optional safeguard that takes
back a step after which more training samples diverge, halving the step size.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import optax

from jaxquad.studies.tuning.errors import TuneError

__all__ = ["Settings", "StepPoint", "check_settings", "make_optimizer", "phi_schedule", "safeguard"]


@dataclass(frozen=True)
class Settings:
    """Optimiser settings.

    Attributes:
        iterations: optimiser iterations K.
        learning_rate: Adam's initial learning rate (in the unconstrained space), cosine-decayed to
            ``final_fraction`` of it at the end.
        final_fraction: the learning rate at the end as a fraction of ``learning_rate``.
        clip_norm: gradients are clipped to this global norm.
        gradient: ``"auto"``, ``"reverse"`` or ``"forward"`` (``gradient.make_gradient``).
        validate_every: iterations between two validations (and the last one).
        checkpoint_every: iterations between two checkpoints (and the last one).
        phi_start: when given [rad/s], the switching layer φ of the training runs is annealed
            geometrically, φ_k = φ_start (φ/φ_start)^(k/(K−1)) at iteration k of K, to the base
            gains' φ (None: φ stays).
        safeguard: a step after which more training samples diverge than before it is taken back
            and retried at half the step size (every later step is halved too); the divergence
            penalty is a jump that no gradient sees coming, and this keeps the descent on the near
            side of it. Off by default: next to a sample on the very edge of divergence (one that a
            step of any size tips over) it halves the step without end.
    """

    iterations: int = 60
    learning_rate: float = 0.05
    final_fraction: float = 0.1
    clip_norm: float = 1.0
    gradient: str = "auto"
    validate_every: int = 10
    checkpoint_every: int = 5
    phi_start: float | None = None
    safeguard: bool = False


def check_settings(settings: Settings) -> None:
    """Raise TuneError at the first setting that is not accepted."""
    checks = [
        ("iterations", isinstance(settings.iterations, int) and settings.iterations >= 1, "an integer >= 1"),
        ("learning_rate", settings.learning_rate > 0.0, "a number > 0"),
        ("clip_norm", settings.clip_norm > 0.0, "a number > 0"),
        ("phi_start", settings.phi_start is None or settings.phi_start > 0.0, "a number > 0 or none"),
        ("gradient", settings.gradient in ("auto", "reverse", "forward"), "one of 'auto', 'reverse', 'forward'"),
    ]
    for name, ok, accepted in checks:
        if not ok:
            raise TuneError(f"tune.{name} = {getattr(settings, name)!r}: expected {accepted}")


def make_optimizer(settings: Settings):
    """``clip_by_global_norm`` then Adam on a cosine-decayed learning rate (checks the settings first)."""
    check_settings(settings)
    schedule = optax.cosine_decay_schedule(
        settings.learning_rate, max(1, settings.iterations), alpha=settings.final_fraction
    )
    return optax.chain(optax.clip_by_global_norm(settings.clip_norm), optax.adam(schedule))


def phi_schedule(settings: Settings, phi_final: float, iteration: int) -> float:
    """φ of the training runs at ``iteration`` (0-based; ``Settings.phi_start``)."""
    if settings.phi_start is None:
        return phi_final
    fraction = iteration / max(1, settings.iterations - 1)
    return settings.phi_start * (phi_final / settings.phi_start) ** fraction


class StepPoint(NamedTuple):
    """Where a step starts: the unconstrained ``params``, the optimiser state ``opt_state``, the
    gradient ``grads`` and the training ``loss`` () at ``params``, and ``diverged`` () the number of
    training samples that diverge there."""

    params: Any
    opt_state: Any
    grads: Any
    loss: Any
    diverged: Any


def safeguard(start: StepPoint, reached: StepPoint, scale, enabled: bool = True):
    """The next step's starting point: ``(point, scale, rejected)``.

    ``start`` is where the last step started, ``reached`` where it ended. When ``reached`` has more
    diverged training samples than ``start`` (and ``enabled``), the step is taken back: ``start``
    with half the ``scale``; otherwise ``reached`` with the same scale.
    """
    if enabled and int(reached.diverged) > int(start.diverged):
        return start, scale / 2, True
    return reached, scale, False
