"""What a tuning run warns about: best validated gains that diverge on validation samples, a
gradient that has been zero for several iterations (the gains then do not move), and settings the
user gave that have no effect on this run (``unread``). ``jaxquad tune`` prints them with its
progress and writes them into report.json."""

from __future__ import annotations

import dataclasses
import json

from jaxquad.config import laws
from jaxquad.config import tune_plan as tune_config
from jaxquad.config.typed import Scenario
from jaxquad.studies import tuning as tune

__all__ = ["ZERO_GRADIENT_ITERATIONS", "unread", "warnings"]

ZERO_GRADIENT_ITERATIONS = 3  # consecutive iterations of zero gradient that are warned about


def _diverging_best(history: list) -> str | None:
    validated = [r for r in history if "validation" in r]
    if not validated:
        return None
    best = min(validated, key=lambda r: r["validation"]["loss"])
    diverged = best["validation"]["diverged"]
    if not diverged:
        return None
    return (
        f"the best validated gains (iteration {best['iteration']}) diverge on {diverged} validation "
        "sample(s); do not fly them without checking"
    )


def _zero_gradient(history: list) -> str | None:
    run = start = 0
    for record in history:
        if record.get("grad_norm") == 0.0:
            run, start = run + 1, start if run else record["iteration"]
            if run >= ZERO_GRADIENT_ITERATIONS:
                return (
                    f"the gradient has been zero since iteration {start}: the gains do not move (every "
                    "training sample diverged, or the tuned gains do not act on the objective)"
                )
        else:
            run = 0
    return None


def unread(scenario: Scenario) -> list:
    """One line for each ``[tune]`` key that the scenario's files give and the run does not read: a
    setting of another method given a value other than its default (``tune.READS``, ``tune.unread``;
    ``tune.diagnose`` reads ``learning_rate`` too), ``tune.switching`` for a law without switching,
    ``tune.objective.alpha`` unless ``tune.objective.aggregate = "cvar"`` and a bound of a gain of
    another law than ``controller.kind`` (a study may bound several laws' gains)."""
    given, settings = scenario.given, tune_config.optimizer_settings(scenario)
    default = {f.name: f.default for f in dataclasses.fields(tune.Settings)}
    diagnosed = ("learning_rate",) if scenario.tune.diagnose else ()
    readers = lambda name: (
        ", ".join(m for m in tune.METHODS if name in tune.READS[m])
        + (", and the gradient methods with tune.starts > 1" if name in tune.SPREAD else "")
    )
    lines = [
        f"tune.{name} = {json.dumps(value)} has no effect with tune.method = {json.dumps(settings.method)} "
        f"(read by {readers(name)})"
        for name in tune.unread(settings)
        if f"tune.{name}" in given and (value := scenario.tune.value(name)) != default[name] and name not in diagnosed
    ]
    kind = scenario.controller.kind
    lines += [
        f"tune.bounds.{name} = {json.dumps(value)} has no effect with controller.kind = {json.dumps(kind)} "
        "(a gain of another law)"
        for name, value in tune_config.given_bounds(scenario).items()
        if name not in laws.tunable(kind)
    ]
    if "tune.switching" in given and tune_config.switching_laws(scenario)[1] is None:
        lines.append(
            f"tune.switching = {json.dumps(scenario.tune.switching)} has no effect with controller.kind = "
            f"{json.dumps(kind)} (a law without switching)"
        )
    if "tune.objective.alpha" in given and scenario.tune.objective.aggregate != "cvar":
        lines.append(
            f"tune.objective.alpha = {json.dumps(scenario.tune.objective.alpha)} has no effect unless "
            'tune.objective.aggregate = "cvar"'
        )
    return lines


def warnings(history: list) -> list:
    """The warnings of a tuning run's history so far (one line each)."""
    return [text for text in (_diverging_best(history), _zero_gradient(history)) if text is not None]
