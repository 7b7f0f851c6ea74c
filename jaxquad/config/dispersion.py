"""A scenario's ``[montecarlo.<group>.<parameter>]`` distributions as typed dispersions.

Each distribution of ``schema.DISPERSED`` becomes a ``sampling.Dispersion`` named by its scenario
key (``truth.mass.amplitude``, ``controller.attitude.mu1``): the columns of a study are named as
its file, and the name salts the parameter's key (``jaxquad.studies.sampling``). A gain is
addressed through ``controllers.gains.parse`` by its scenario key (``mu1``, ``lambda``) in the
gains pytree of the scenario's law. A normal distribution without ``low``/``high`` is truncated to
the parameter's accepted range.
"""

from __future__ import annotations

import math

from jaxquad.config.schema import DISPERSED
from jaxquad.config.typed import Scenario, Section
from jaxquad.studies import sampling

__all__ = ["dispersions"]


def _distribution(spec: Section, base):
    """The Uniform, Normal or Choice of one ``[montecarlo...]`` section, or None for ``fixed``."""
    if spec.kind == "uniform":
        return sampling.Uniform(spec.low, spec.high)
    if spec.kind == "normal":
        low = -math.inf if base.low is None else base.low
        high = math.inf if base.high is None else base.high
        low, high = (low if spec.low is None else spec.low), (high if spec.high is None else spec.high)
        return sampling.Normal(spec.mean, spec.std, low, high)
    if spec.kind == "choice":
        return sampling.Choice(spec.values, spec.weights)
    return None


def dispersions(scenario: Scenario, gains) -> tuple:
    """The dispersions of a Scenario, in the order of ``schema.DISPERSED``; ``gains`` is the gains
    pytree of its law (``scenario.build(scenario).gains``)."""
    out = []
    for group, parameters in DISPERSED.items():
        node = scenario.montecarlo.section(group)
        for name, base in parameters.items():
            distribution = _distribution(node.value(name), base)
            if distribution is None:
                continue
            if group.startswith("controller."):
                out.append(sampling.gain(gains, name, distribution, column=f"{group}.{name}"))
            else:
                out.append(sampling.parameter(f"{group}.{name}", distribution))
    return tuple(out)
