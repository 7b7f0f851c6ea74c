"""The numbers of a scenario that a float dtype cannot hold.

A value that float64 accepts may overflow in float32, underflow to zero there, or give a vector
whose norm overflows (a quaternion of norm 1e30). ``check_representable`` refuses such a scenario
before it is built in that dtype, naming the key.
"""

from __future__ import annotations

import math

import numpy as np

from jaxquad.config.keys import ScenarioError
from jaxquad.config.shown import shown
from jaxquad.config.typed import Scenario

__all__ = ["check_representable"]


def _numbers(value) -> list:
    """The finite numbers in a value (a number, or lists of them), in order."""
    if isinstance(value, list):
        return [x for item in value for x in _numbers(item)]
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        return []
    return [value]


def _problem(value, info: np.finfo) -> str | None:
    """Why ``value`` does not fit a float of ``info``, or None."""
    numbers = _numbers(value)
    for x in numbers:
        if abs(x) > info.max:
            return f"overflows (the largest is {float(info.max):.3g})"
        if x != 0 and abs(x) < info.tiny:
            return f"underflows to 0 or loses its digits (the smallest normal is {float(info.tiny):.3g})"
    if len(numbers) > 1 and not np.isfinite(np.sqrt(np.sum(np.square(np.asarray(numbers, info.dtype))))):
        return "its norm overflows"
    return None


def _check(node: dict, path: str, info: np.finfo) -> None:
    for key, value in node.items():
        dotted = f"{path}.{key}" if path else key
        if isinstance(value, dict):
            _check(value, dotted, info)
            continue
        problem = _problem(value, info)
        if problem is not None:
            raise ScenarioError(f"{dotted} = {shown(value)}: {problem} in {info.dtype}; run in float64 (--x64)")


def check_representable(scenario: Scenario, dtype) -> None:
    """Raise ScenarioError at the first number of ``scenario`` that ``dtype`` cannot hold (module docstring)."""
    info = np.finfo(dtype)
    if info.bits < 64:
        with np.errstate(over="ignore"):
            _check(scenario.document(), "", info)
