"""``tune.method = "hybrid"``: CMA-ES for the basin, then the line search to polish.

The first ⌈F K⌉ of the K iterations (F = ``Settings.cmaes_fraction``), or the first F T seconds of
a run with a time limit T when that comes first, are CMA-ES generations (``population``); the rest
are line-search iterations (``line_search``) from CMA-ES's best candidate.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import jax.numpy as jnp

from jaxquad.studies.tuning.line_search import line_search
from jaxquad.studies.tuning.method import Method
from jaxquad.studies.tuning.optimizer import Settings
from jaxquad.studies.tuning.population import population
from jaxquad.studies.tuning.problem import Problem

__all__ = ["HybridState", "hybrid"]


class HybridState(NamedTuple):
    """``search`` CMA-ES's state, ``polish`` the line search's and ``polishing`` () whether the
    second phase has begun."""

    search: Any
    polish: Any
    polishing: Any


def hybrid(problem: Problem, settings: Settings, u0, unravel, time_limit: float | None = None) -> Method:
    """The Method of CMA-ES then the line search (module docstring)."""
    search = population(problem, settings, u0, unravel, "cmaes")
    polish = line_search(problem, settings, u0, unravel)
    switch = math.ceil(settings.cmaes_fraction * settings.iterations)
    seconds_limit = math.inf if time_limit is None else settings.cmaes_fraction * time_limit

    def start():
        params, search_state = search.start()
        return params, HybridState(search_state, polish.start()[1], jnp.asarray(False))

    def step(params, state: HybridState, iteration, base_gains, seconds):
        polishing = bool(state.polishing) or iteration >= switch or seconds > seconds_limit
        if polishing:
            params, polish_state, record = polish.step(params, state.polish, iteration, base_gains, seconds)
            return params, state._replace(polish=polish_state, polishing=jnp.asarray(True)), record
        params, search_state, record = search.step(params, state.search, iteration, base_gains, seconds)
        return params, state._replace(search=search_state), record

    return Method(start, step)
