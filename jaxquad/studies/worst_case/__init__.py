"""Worst-case search over time-varying uncertainty: the knot signals (``box``) of the plant's uncertain
channels inside a box that maximise a metric of the flown loop (``problem``), found by gradient ascent
through the smooth surrogate law or by the baselines under the same budget (``methods``)."""

from jaxquad.studies.worst_case.box import CHANNELS, Box, knot_times, plant_with, uniform, values
from jaxquad.studies.worst_case.methods import (
    METHODS,
    Budget,
    Found,
    Search,
    State,
    families,
    family_box,
    make,
    run,
    search,
)
from jaxquad.studies.worst_case.problem import Problem, Score, cost, scores
from jaxquad.studies.worst_case.settings import Settings

__all__ = [
    "CHANNELS",
    "METHODS",
    "Box",
    "Budget",
    "Found",
    "Problem",
    "Score",
    "Search",
    "Settings",
    "State",
    "cost",
    "families",
    "family_box",
    "knot_times",
    "make",
    "plant_with",
    "run",
    "scores",
    "search",
    "uniform",
    "values",
]
