"""The PRNG seeds that a study accepts: integers in [0, SEED_MAX].

Without x64, JAX keeps only the low 32 bits of a seed (``jax.random.key(2**32 + 5)`` is
``key(5)``), so a larger seed would give a float32 run the samples of another seed. This module
imports nothing of JAX, so that the scenario schema can name the range before JAX is imported.
"""

from __future__ import annotations

__all__ = ["SEED_MAX", "problem"]

SEED_MAX = 2**32 - 1


def problem(name: str, seed) -> str | None:
    """Why ``seed``, given as ``name``, is not an accepted seed (one line), or None."""
    if isinstance(seed, bool) or not hasattr(seed, "__index__") or not 0 <= seed <= SEED_MAX:
        return f"{name} = {seed!r}: expected an integer in [0, {SEED_MAX}] (2**32 - 1)"
    return None
