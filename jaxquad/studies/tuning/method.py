"""The interface of a tuning method, as ``loop.tune`` drives it.

A method is built from the Problem, the Settings, the flat starting vector u0 (n,) and ``unravel``
(u → the params dict of ``bounds.to_unconstrained``), and gives two functions:

* ``start() -> (params (K, n), state)``: the first iterates of its K starts and its own state (a
  pytree of arrays, so that a checkpoint keeps it);
* ``step(params, state, iteration, base_gains, seconds) -> (params, state, record)``: one iteration
  from the iterates ``params`` at the 0-based ``iteration``, the training runs flying
  ``base_gains`` (φ annealed) and ``seconds`` spent so far. The ``record`` holds ``loss`` (the
  training loss of the best start at the iteration's start; a population method: its generation's
  best), ``start`` (that start's index), ``diverged`` (its diverged training samples) and
  ``gradient`` (whether the iteration stepped along a gradient), and may hold more
  (``grad_norm``, ``step_scale``, ``best_so_far`` …).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

__all__ = ["Method", "best_start"]


class Method(NamedTuple):
    """A tuning method's ``start`` and ``step`` (module docstring)."""

    start: Callable
    step: Callable


def best_start(losses, diverged) -> dict:
    """The record fields of the start with the lowest of ``losses`` (K,): ``loss``, ``start``,
    ``diverged`` (of ``diverged`` (K,)), and ``losses`` (every start's) when K > 1."""
    losses = np.asarray(losses, np.float64)
    k = int(np.argmin(np.where(np.isnan(losses), np.inf, losses)))
    record = {"loss": float(losses[k]), "start": k, "diverged": int(np.asarray(diverged)[k])}
    if losses.size > 1:
        record["losses"] = losses.tolist()
    return record
