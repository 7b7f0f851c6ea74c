"""The tuned gains and their bounded parametrisation.

A tuned gain is addressed by its gain path (``jaxquad.controllers.gains.parse``) and lives in an
unconstrained space ``u`` (one scalar per gain component), mapped into its bounds ``[low, high]`` by

    x = low + (high − low) σ(u)      for a finite ``high``  (bounded sigmoid)
    x = low + e^u                    for ``high = ∞``       (shifted log)

so every step of the optimiser gives admissible gains.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import jax
import jax.numpy as jnp

from jaxquad.controllers import gains as gain_paths
from jaxquad.studies.tuning.errors import TuneError

__all__ = ["Bound", "check_bounds", "resolve", "to_gains", "to_unconstrained"]


@dataclass(frozen=True)
class Bound:
    """A tuned gain: its field ``path`` in the gains pytree (a tuple of field names, ``resolve``
    gives it from a name) and its bounds ``low < high`` in the gain's unit (``high`` may be inf);
    ``key`` is how the user named it, which the errors about it show (None: ``tune.bounds.<name>``)."""

    path: tuple
    low: float
    high: float
    key: str | None = None

    @property
    def name(self) -> str:
        """The dotted path, e.g. ``"attitude.mu1"``: the key of this gain in ``params``."""
        return ".".join(self.path)

    @property
    def shown(self) -> str:
        """The bound as its errors show it: ``key = [low, high]``."""
        return f"{self.key or f'tune.bounds.{self.name}'} = [{self.low!r}, {self.high!r}]"


def resolve(gains, name: str) -> tuple:
    """The field path of a gain given by its name (``mu1``, ``attitude.mu1``; ``lambda``, ``c1/c2``,
    ``psi_hat(0)`` and ``Lambda_hat(0)`` are aliases); raises TuneError naming what is accepted."""
    try:
        return gain_paths.parse(gains, name)
    except gain_paths.GainPathError as err:
        raise TuneError(f"tune.gains = {err}") from None


def _number(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def check_bounds(gains, bounds) -> None:
    """Raise TuneError unless ``bounds`` is a non-empty sequence of Bound, each naming a gain of
    ``gains`` (a leaf path), none twice, with numbers ``0 <= low < high`` around the gain's start."""
    if not isinstance(bounds, (tuple, list)) or not bounds or not all(isinstance(b, Bound) for b in bounds):
        raise TuneError(
            f"tune.bounds = {bounds!r}: expected a non-empty tuple of Bound (the tuned gains: without one, "
            "nothing is tuned)"
        )
    paths = [path for path, _ in gain_paths.leaves(gains)]
    seen: dict = {}
    for bound in bounds:
        if not isinstance(bound.path, tuple) or bound.path not in paths:
            raise TuneError(
                f"Bound.path = {bound.path!r}: names no gain of this law; expected a tuple of field names "
                f"(tune.resolve(gains, name) gives it), one of: {', '.join('.'.join(p) for p in paths)}"
            )
        if bound.path in seen:
            raise TuneError(f"{bound.shown}: the gain is bounded twice (also {seen[bound.path].shown}); expected once")
        seen[bound.path] = bound
        if not (_number(bound.low) and _number(bound.high)):
            raise TuneError(f"{bound.shown}: expected numbers 0 <= low < high")
        if not (0.0 <= bound.low < bound.high) or math.isnan(bound.high):
            raise TuneError(f"{bound.shown}: expected 0 <= low < high")
        for value in jax.tree.leaves(gain_paths.get(gains, bound.path)):
            value = float(value)
            if not bound.low < value < bound.high:
                raise TuneError(
                    f"{bound.shown}: the gain starts at {value!r}, outside; expected "
                    f"{bound.low!r} < value < {bound.high!r}"
                )


def _forward(u, bound: Bound):
    if math.isinf(bound.high):
        return bound.low + jnp.exp(u)
    return bound.low + (bound.high - bound.low) * jax.nn.sigmoid(u)


def _inverse(x, bound: Bound):
    if math.isinf(bound.high):
        return jnp.log(x - bound.low)
    fraction = (x - bound.low) / (bound.high - bound.low)
    return jnp.log(fraction) - jnp.log1p(-fraction)


def to_unconstrained(gains, bounds) -> dict:
    """``{bound.name: u}`` of the tuned gains (leaves as in the gains: scalars or Vector3s)."""
    return {b.name: jax.tree.map(lambda x, b=b: _inverse(x, b), gain_paths.get(gains, b.path)) for b in bounds}


def to_gains(params: dict, base, bounds):
    """The gains pytree ``base`` with the tuned fields replaced by their values at ``params``."""
    for bound in bounds:
        value = jax.tree.map(lambda u, b=bound: _forward(u, b), params[bound.name])
        base = gain_paths.replace(base, bound.path, value)
    return base
