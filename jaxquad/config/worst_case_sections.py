"""The ``[worst_case]`` sections of a worst-case search (``jaxquad worst-case``): the search's
settings, its horizon and step, the objective, and in ``[worst_case.bounds]`` the box of each
uncertain channel (a channel is searched where its bound is > 0).

The search's settings default to ``studies.worst_case.Settings``'s. Bounds are given relative to the
vehicle, so that one file serves every vehicle: mass and inertia as a fraction of their nominal
values, the force as a fraction of the nominal weight m0 g, the torque as an angular acceleration
times the nominal inertia (``config.worst_case_plan.box``).
"""

from __future__ import annotations

from jaxquad.config.files import OUTPUT_DIRS
from jaxquad.config.keys import Key, dataclass_defaults, nonnegative, positive, seed
from jaxquad.config.montecarlo_sections import RANKING_METRICS
from jaxquad.studies import worst_case

__all__ = ["WORST_CASE_SECTIONS"]

_SETTINGS = dataclass_defaults(worst_case.Settings)


def _count(default, doc, low=1):
    return Key("int", default, "-", doc, low=low, open_low=False)


_SEARCH = {
    "method": Key(
        "choice",
        _SETTINGS["method"],
        "-",
        "gradient (Adam up the smooth surrogate's gradient, restarts batched); cmaes; sep_cmaes (diagonal "
        "CMA-ES); mc_uniform (knots uniform in the box); mc_families (the signal families, clipped to the box)",
        choices=worst_case.METHODS,
    ),
    "objective": Key(
        "choice", "pos_rms_window", "-", "metric maximised (as `jaxquad simulate` reports it)", choices=RANKING_METRICS
    ),
    "knots": _count(32, "knots per scalar channel, equally spaced over the horizon", low=2),
    "horizon": positive(30.0, "s", "duration of each candidate's run (the knots span it)"),
    "dt": Key(
        "float",
        0.01,
        "s",
        "integration step of the search (0: integration.dt); re-flown at integration.dt",
        low=0.0,
        open_low=False,
    ),
    "budget": nonnegative("float", 60.0, "s", "wall clock of the search, compilation included (0: no limit)"),
    "iterations": _count(0, "iterations of the search (0: no limit; budget or iterations must be set)", low=0),
    "restarts": _count(_SETTINGS["restarts"], "points the gradient method ascends at once"),
    "learning_rate": positive(_SETTINGS["learning_rate"], "rad", "the gradient method's Adam step in z"),
    "sigma": positive(_SETTINGS["sigma"], "rad", "CMA-ES's initial step size in z"),
    "batch": _count(_SETTINGS["batch"], "candidates per Monte Carlo batch"),
    "seed": seed(_SETTINGS["seed"], "PRNG seed of the starting points, of CMA-ES and of the Monte Carlo draws"),
    "samples": _count(256, "Monte Carlo samples (uniform knots and signal families) the worst case is ranked against"),
    "dir": Key("str", OUTPUT_DIRS["worst_case"], "-", "output directory of `jaxquad worst-case`"),
}

_BOUNDS = {
    "mass": nonnegative("float", 0.2, "-", "abs(m(t)/m0 - 1) <= bound (0: mass not searched)", high=0.9),
    "inertia": nonnegative("float", 0.0, "-", "abs(J_ii(t)/J0_ii - 1) <= bound per axis (0: not searched)", high=0.9),
    "force": nonnegative("float", 0.2, "m0 g", "abs(f_d,i(t)) <= bound m0 g per axis of {I} (0: not searched)"),
    "torque": nonnegative("float", 0.0, "rad/s^2", "abs(tau_d,i(t)) <= bound J0_ii per axis of {B} (0: not searched)"),
}

WORST_CASE_SECTIONS = {"worst_case": _SEARCH, "worst_case.bounds": _BOUNDS}
