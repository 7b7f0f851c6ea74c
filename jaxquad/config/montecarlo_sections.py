"""The ``[montecarlo]`` section: a Monte Carlo study's settings and, in the sub-sections
``[montecarlo.<group>.<parameter>]``, one distribution per dispersed parameter (``DISPERSED``).

A distribution is a kinded section (``DISTRIBUTIONS``): its keys take the type, unit and accepted
range of the parameter it draws. ``rank_by`` accepts the scalar scores of ``sim.metrics.Metrics``.
"""

from __future__ import annotations

import inspect

from jaxquad.config.files import OUTPUT_DIRS
from jaxquad.config.gain_keys import DISPERSIBLE
from jaxquad.config.keys import Key, nonnegative, positive, seed
from jaxquad.config.kinds import KINDED
from jaxquad.config.sections import SCENARIO_SECTIONS
from jaxquad.sim import metrics
from jaxquad.studies import montecarlo

__all__ = [
    "DISPERSED",
    "DISTRIBUTIONS",
    "MONTECARLO_KINDED",
    "MONTECARLO_SECTIONS",
    "OFFSET_GROUPS",
    "RANKING_METRICS",
    "distribution_keys",
]

# Scalar metrics that can rank the worst samples.
RANKING_METRICS = metrics.scalar_fields()

# The study function's keyword defaults are the section's defaults (written once, there).
_STUDY = {
    name: parameter.default
    for name, parameter in inspect.signature(montecarlo.montecarlo).parameters.items()
    if parameter.default is not inspect.Parameter.empty
}

_SETTINGS = {
    "samples": Key("int", 100, "-", "number of samples N", low=1, open_low=False),
    "seed": seed(0, "PRNG seed; sample i is drawn from fold_in(key(seed), i)"),
    "chunk_size": Key(
        "int",
        _STUDY["chunk_size"],
        "samples",
        "samples per compiled batch; a multiple of the device count",
        low=1,
        open_low=False,
    ),
    "record_every": positive(
        _STUDY["record_every"],
        "s",
        "interval of the per-sample error series; a multiple of the step that divides integration.duration",
    ),
    "worst": Key(
        "int", _STUDY["worst"], "-", "number of worst samples listed in summary.json and plotted", low=1, open_low=False
    ),
    "rank_by": Key("choice", _STUDY["rank_by"], "-", "metric that ranks the worst samples", choices=RANKING_METRICS),
    "dir": Key("str", OUTPUT_DIRS["montecarlo"], "-", "output directory of `jaxquad montecarlo`"),
}


def _truth_parameters(kinds: dict) -> dict:
    """The dispersible parameters of a truth profile, named after their kind's keys."""
    return {
        "amplitude": kinds["sinusoid"]["amplitude"],
        "frequency": kinds["sinusoid"]["frequency"],
        "phase": kinds["sinusoid"]["phase"],
        "step_time": kinds["step"]["time"],
        "step_size": kinds["step"]["size"],
        "walk_sigma": kinds["random_walk"]["sigma"],
    }


def _disturbance_parameters(part: str, unit: str, frame: str) -> dict:
    return {
        "offset": Key("vec3", 0.0, unit, f"constant {part} in {frame} (replaces the scenario's constant part)"),
        "gust_sigma": nonnegative(
            "vec3", 0.0, unit, "std of a Dryden gust (correlation time 1 s) drawn anew for every sample"
        ),
    }


def _gains(section: str) -> dict:
    """The Keys of the dispersible gains of a controller section (their declaration's ``dispersible``)."""
    return {name: SCENARIO_SECTIONS[section][name] for name in DISPERSIBLE[section]}


# Dispersed parameters: group -> {parameter: Key giving its type, unit, meaning and accepted range}.
# A drawn value replaces the nominal one, except in OFFSET_GROUPS, where it is added to it.
DISPERSED = {
    "truth.mass": _truth_parameters(KINDED["truth.mass"]),
    "truth.inertia": _truth_parameters(KINDED["truth.inertia"]),
    "initial": {
        "position": Key("vec3", 0.0, "m", "offset added to p(0) in {I}"),
        "velocity": Key("vec3", 0.0, "m/s", "offset added to v(0) in {I}"),
        "omega": Key("vec3", 0.0, "rad/s", "offset added to w(0) in {B}"),
        "attitude_deg": Key(
            "float",
            0.0,
            "deg",
            "angle a of an extra rotation about a uniformly random body axis n: Q(0) <- Q(0) x [cos a/2, sin a/2 n]",
        ),
    },
    "disturbance.force": _disturbance_parameters("force", "N", "{I}"),
    "disturbance.torque": _disturbance_parameters("torque", "N m", "{B}"),
    **{section: _gains(section) for section in DISPERSIBLE},
}
OFFSET_GROUPS = ("initial",)

# Distribution kinds and what they draw (their keys: distribution_keys).
DISTRIBUTIONS = {
    "fixed": "the scenario's value (not dispersed)",
    "uniform": "uniform on [low, high]",
    "normal": "normal, truncated to [low, high] and to the parameter's accepted range",
    "choice": "one of the values, with probabilities proportional to the weights",
}


def distribution_keys(base: Key) -> dict:
    """Distribution kinds of one parameter (``DISTRIBUTIONS``) and their keys: ``base`` gives the type,
    unit and range of its values."""

    def value(doc, required=True, type_=None):
        return Key(
            type_ or base.type,
            None,
            base.unit,
            doc,
            low=base.low,
            high=base.high,
            open_low=base.open_low,
            required=required,
        )

    return {
        "fixed": {},
        "uniform": {"low": value("lower bound"), "high": value("upper bound (>= low)")},
        "normal": {
            "mean": value("mean"),
            "std": Key(base.type, None, base.unit, "standard deviation", low=0.0, required=True),
            "low": value("truncation below (default: the parameter's range)", required=False),
            "high": value("truncation above, > low (default: the parameter's range)", required=False),
        },
        "choice": {
            "values": value("values to choose from (each component independently)", type_="list"),
            "weights": Key(
                "list", None, "-", "relative probabilities of the values (default: equal)", low=0.0, open_low=False
            ),
        },
    }


def _group_tables() -> dict:
    """The tables that hold the distributions: ``montecarlo.truth``, ``montecarlo.truth.mass``, ..."""
    tables: dict = {}
    for group in DISPERSED:
        parts = group.split(".")
        for depth in range(1, len(parts) + 1):
            tables.setdefault("montecarlo." + ".".join(parts[:depth]), {})
    return tables


MONTECARLO_SECTIONS = {"montecarlo": _SETTINGS, **_group_tables()}
# ``[montecarlo.<group>.<parameter>]`` -> its distribution kinds; a parameter without a kind is "fixed".
MONTECARLO_KINDED = {
    f"montecarlo.{group}.{name}": distribution_keys(base)
    for group, parameters in DISPERSED.items()
    for name, base in parameters.items()
}
