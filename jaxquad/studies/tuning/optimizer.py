"""The tuning settings, Adam and its step rules.

``Settings`` (every method's settings, ``METHODS``); optax's ``clip_by_global_norm`` then Adam on a
cosine-decayed learning rate; the switching layer φ of the training runs optionally annealed over the
iterations; and an optional safeguard that takes back a step after which more training samples
diverge, halving the step size.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from jaxquad.studies.tuning.errors import TuneError

__all__ = [
    "GRADIENT_METHODS",
    "METHODS",
    "READS",
    "SPREAD",
    "Settings",
    "StepPoint",
    "check_settings",
    "make_optimizer",
    "phi_schedule",
    "safeguard",
    "unread",
]

# The tuning methods (``Settings.method``); the first three step along gradients.
GRADIENT_METHODS = ("adam", "lbfgs", "line_search")
METHODS = (*GRADIENT_METHODS, "cmaes", "random", "hybrid")
# The Settings each method reads beside the loop's own (``iterations``, ``validate_every``,
# ``checkpoint_every``, ``phi_start``), and those that a gradient method's extra starts read (starts > 1).
READS = {
    "adam": ("learning_rate", "final_fraction", "clip_norm", "gradient", "safeguard", "starts"),
    "line_search": ("learning_rate", "gradient", "gradient_samples", "candidates", "starts"),
    "lbfgs": ("learning_rate", "gradient", "candidates", "starts"),
    "cmaes": ("population", "seed", "sigma", "starts"),
    "random": ("population", "seed", "starts"),
    "hybrid": (
        *("population", "seed", "sigma", "cmaes_fraction"),
        *("learning_rate", "gradient", "gradient_samples", "candidates", "starts"),
    ),
}
SPREAD = ("seed", "sigma")
_LOOP = ("method", "iterations", "validate_every", "checkpoint_every", "phi_start")


@dataclass(frozen=True)
class Settings:
    """Tuning settings.

    Attributes:
        method: ``"adam"`` (clipped Adam, this module), ``"line_search"`` and ``"lbfgs"`` (a
            gradient direction and a batched line search, ``line_search``), ``"cmaes"`` and
            ``"random"`` (a population per iteration, ``population``) or ``"hybrid"`` (CMA-ES, then
            the line search from its best, ``population``).
        iterations: optimiser iterations K (a population method: generations).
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
            step of any size tips over) it halves the step without end. Adam only.
        starts: the gradient methods optimise this many starting points together, batched: the
            base gains and ``starts − 1`` points u₀ + σ z, z ~ N(0, I) (PRNG ``seed``); the best
            validated iterate of any start wins.
        seed: PRNG seed of the extra starts and of the population methods' draws.
        sigma: σ, the spread of the extra starts and CMA-ES's initial step size, in u.
        gradient_samples: ``line_search`` takes its gradient over this many training samples,
            rotating through the batch (None: all); its candidates are scored on all of them.
        candidates: the line search's step sizes per iteration, besides a step of 0.
        population: candidates per generation of ``cmaes`` and ``random`` (None: CMA-ES's
            default 4 + ⌊3 ln n⌋ for n tuned components).
        cmaes_fraction: ``hybrid`` runs CMA-ES for this fraction of the iterations (and of the
            time limit), then the line search from CMA-ES's best.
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
    method: str = "adam"
    starts: int = 1
    seed: int = 0
    sigma: float = 0.5
    gradient_samples: int | None = 8
    candidates: int = 6
    population: int | None = None
    cmaes_fraction: float = 0.3


def check_settings(settings: Settings) -> None:
    """Raise TuneError at the first setting that is not accepted."""
    checks = [
        ("method", settings.method in METHODS, "one of " + ", ".join(repr(m) for m in METHODS)),
        ("iterations", isinstance(settings.iterations, int) and settings.iterations >= 1, "an integer >= 1"),
        ("learning_rate", settings.learning_rate > 0.0, "a number > 0"),
        ("clip_norm", settings.clip_norm > 0.0, "a number > 0"),
        ("phi_start", settings.phi_start is None or settings.phi_start > 0.0, "a number > 0 or none"),
        ("gradient", settings.gradient in ("auto", "reverse", "forward"), "one of 'auto', 'reverse', 'forward'"),
        ("starts", _count(settings.starts), "an integer >= 1"),
        ("sigma", settings.sigma > 0.0, "a number > 0"),
        ("gradient_samples", settings.gradient_samples is None or _count(settings.gradient_samples), "an integer >= 1"),
        ("candidates", _count(settings.candidates), "an integer >= 1"),
        ("population", settings.population is None or _count(settings.population, 2), "an integer >= 2 or none"),
        ("cmaes_fraction", 0.0 < settings.cmaes_fraction < 1.0, "a number in (0, 1)"),
        ("starts", settings.starts == 1 or settings.method in GRADIENT_METHODS, "1 with a population method"),
        ("safeguard", not settings.safeguard or settings.method == "adam", "false unless tune.method = 'adam'"),
    ]
    for name, ok, accepted in checks:
        if not ok:
            raise TuneError(f"tune.{name} = {getattr(settings, name)!r}: expected {accepted}")


def unread(settings: Settings) -> tuple:
    """The names of the Settings fields that ``settings.method`` does not read (``READS``)."""
    reads = READS[settings.method] + (SPREAD if settings.starts > 1 else ())
    return tuple(f.name for f in fields(Settings) if f.name not in (*_LOOP, *reads))


def _count(value, low: int = 1) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= low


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
    """The next step's starting point: ``(point, scale, rejected)``, start by start.

    ``start`` is where the last step started, ``reached`` where it ended, each leaf with a leading
    (K,) axis of starts (or none: one start); ``scale`` and ``rejected`` are (K,). When ``reached``
    has more diverged training samples than ``start`` (and ``enabled``), the step is taken back:
    ``start`` with half the ``scale``; otherwise ``reached`` with the same scale.
    """
    rejected = jnp.logical_and(enabled, reached.diverged > start.diverged)
    pick = lambda a, b: jnp.where(jnp.reshape(rejected, rejected.shape + (1,) * (a.ndim - rejected.ndim)), a, b)
    return jax.tree.map(pick, start, reached), jnp.where(rejected, scale / 2, scale), rejected
