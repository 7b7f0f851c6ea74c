"""Validation of a scenario dict against the schema, before anything is traced or compiled.

``validate`` checks every key (``keys.check``), then the relations between keys (steps that divide
the run, c1 < c2, rotors that can lift the vehicle, ...), and raises ``ScenarioError`` at the first
value it does not accept, with a one-line message naming the key, the value and what is accepted.
"""

from __future__ import annotations

import math

import numpy as np

from jaxquad.config import typed
from jaxquad.config.keys import ScenarioError, check
from jaxquad.config.kinds import AXES
from jaxquad.config.lookup import section, values
from jaxquad.config.schema import KIND_DEFAULTS, KINDED, LAW_SECTIONS, SECTIONS
from jaxquad.config.shown import shown, shown_key
from jaxquad.config.typed import Scenario
from jaxquad.controllers import qasmc_gains

__all__ = ["MAX_STEPS", "relations", "validate"]

MAX_STEPS = 2**31 - 1  # plant steps of a run: the rollout counts its steps in int32 (sim.time_loop)


def _nested(path: str) -> set:
    """Names of the sections directly inside ``path``."""
    paths = list(SECTIONS) + list(KINDED)
    if not path:
        return {s.split(".")[0] for s in paths if s}
    depth = path.count(".") + 1
    return {s.split(".")[-1] for s in paths if s.startswith(path + ".") and s.count(".") == depth}


def _check_section(doc: dict, path: str, keys: dict, given_as: dict) -> None:
    """Every key of the table at ``path`` is known and accepted; required keys are given."""
    node = section(doc, path)
    if not isinstance(node, dict):
        raise ScenarioError(f"{path} = {shown(node)}: expected a table")
    allowed = set(keys) | ({"kind"} if path in KINDED else set())
    nested = _nested(path)
    for name, value in node.items():
        full = f"{path}.{shown_key(name)}" if path else shown_key(name)
        if name in nested:
            continue
        if name not in allowed:
            accepted = ", ".join(sorted(allowed | nested)) or "none"
            raise ScenarioError(f"{full} = {shown(value)}: unknown key; accepted keys here: {accepted}")
        if name in keys:  # a kinded section's "kind" was checked by the caller
            check(given_as.get(full, full), value, keys[name])
    for name, key in keys.items():
        if key.required and name not in node:
            raise ScenarioError(
                f"{path}.{name} = (missing): expected {key.accepted()}, required with kind = {shown(node.get('kind'))}"
            )


def _groups() -> set:
    """Tables that only hold sections (``truth``, ``disturbance``), not keys of their own."""
    paths = set(SECTIONS) | set(KINDED)
    prefixes = {".".join(p.split(".")[:i]) for p in paths for i in range(1, p.count(".") + 1)}
    return prefixes - paths


def _check_tables(doc: dict, given_as: dict) -> None:
    """Each key on its own: known, of its type and in its range; each kind one of its section's."""
    for path in sorted(_groups()):
        _check_section(doc, path, {}, given_as)
    for path, keys in SECTIONS.items():
        _check_section(doc, path, keys, given_as)
    for path, kinds in KINDED.items():
        node = section(doc, path)
        if not isinstance(node, dict):
            raise ScenarioError(f"{path} = {shown(node)}: expected a table")
        kind = node.get("kind", KIND_DEFAULTS.get(path))
        if not isinstance(kind, str) or kind not in kinds:  # a table or an array as kind is unhashable
            raise ScenarioError(f"{path}.kind = {shown(kind)}: expected one of {', '.join(shown(k) for k in kinds)}")
        _check_section(doc, path, kinds[kind], given_as)


def _whole(ratio: float, tolerance: float) -> bool:
    return math.isfinite(ratio) and abs(ratio - round(ratio)) <= tolerance  # inf: control_dt = 1e308


def periods(integration) -> tuple:
    """``(T_a [s], A)`` of sampled mode: the attitude loop's period, ``1/integration.rates.attitude`` or
    ``integration.control_dt``, and the attitude periods per position period, ``T_p / T_a`` with
    ``T_p = 1/integration.rates.position`` (default T_a, so A = 1: both loops every period)."""
    rates = integration.rates
    attitude = 1.0 / rates.attitude if rates.attitude is not None else integration.control_dt
    position = 1.0 / rates.position if rates.position is not None else attitude
    return attitude, max(1, round(position / attitude))


def _check_rates(scenario: Scenario) -> None:
    """``[integration.rates]``: sampled mode only, the attitude rate that of control_dt where both are
    given, the position period a whole multiple of the attitude period, and the loops apart only for a
    cascade law."""
    from jaxquad.config import laws  # the laws import the controllers, which this module does not need

    integ = scenario.integration
    rates = integ.rates
    given = [name for name in ("position", "attitude") if rates.value(name) is not None]
    if not given:
        return
    first = f"integration.rates.{given[0]} = {shown(rates.value(given[0]))}"
    if integ.mode != "sampled":
        raise ScenarioError(
            f"{first}: expected none with integration.mode = {shown(integ.mode)} (rates need 'sampled')"
        )
    product = integ.control_dt * rates.attitude if rates.attitude is not None else 1.0
    if "integration.control_dt" in scenario.given and not (_whole(product, 1e-6) and round(product) == 1):
        raise ScenarioError(
            f"integration.rates.attitude = {shown(rates.attitude)}: expected 1/integration.control_dt = "
            f"{1.0 / integ.control_dt:.9g} where both are given (the attitude loop's period is control_dt)"
        )
    attitude, steps = periods(integ)
    ratio = (1.0 / rates.position) / attitude if rates.position is not None else 1.0
    if not _whole(ratio, 1e-6) or round(ratio) < 1:
        raise ScenarioError(
            f"integration.rates.position = {shown(rates.position)}: expected the attitude rate "
            f"{1.0 / attitude:.9g} Hz divided by a whole number (its period a whole multiple of the attitude loop's)"
        )
    if steps > 1 and not laws.LAWS[scenario.controller.kind].loops:
        raise ScenarioError(
            f"{first}: controller.kind = {shown(scenario.controller.kind)} has no position and attitude loops "
            "apart; expected the two rates equal (a cascade law: qabc_qasmc, euler_fts)"
        )


def _check_integration(scenario: Scenario) -> None:
    """dt divides the run; in sampled mode the attitude loop's period (control_dt, or
    ``integration.rates``: ``_check_rates``) is a multiple of dt, the position loop's divides the run,
    and the delay is a multiple of the attitude loop's period."""
    integ = scenario.integration
    _check_rates(scenario)
    dt, duration, delay = integ.dt, integ.duration, integ.delay
    control_dt, steps = periods(integ)
    key = "integration.rates.attitude" if integ.rates.attitude is not None else "integration.control_dt"
    if duration / dt > MAX_STEPS:
        raise ScenarioError(
            f"integration.duration = {shown(duration)}: gives {duration / dt:.3g} steps of integration.dt = "
            f"{shown(dt)}; expected at most {MAX_STEPS} (2**31 - 1) steps"
        )
    if not _whole(duration / dt, 1e-6 * max(1.0, duration / dt)) or round(duration / dt) < 1:  # dt = 1e8: 0 steps
        raise ScenarioError(
            f"integration.dt = {shown(dt)}: must divide integration.duration = {shown(duration)} into a whole "
            "number of steps (at least 1)"
        )
    if integ.mode == "sampled":
        value = integ.rates.attitude if integ.rates.attitude is not None else control_dt
        if not _whole(control_dt / dt, 1e-6) or round(control_dt / dt) < 1:
            period = "period" if integ.rates.attitude is not None else "value"
            raise ScenarioError(
                f"{key} = {shown(value)}: its {period} must be a whole multiple of integration.dt = {shown(dt)}"
            )
        count = duration / (control_dt * steps)
        if not _whole(count, 1e-6 * max(1.0, count)) or round(count) < 1:
            loop = "the position loop's period" if steps > 1 else f"{key}'s period"
            raise ScenarioError(
                f"{key} = {shown(value)}: {loop} must divide integration.duration = {shown(duration)} (at least once)"
            )
    if delay > 0.0 and (integ.mode != "sampled" or not _whole(delay / control_dt, 1e-6)):
        raise ScenarioError(
            f"integration.delay = {shown(delay)}: expected 0, or with integration.mode = "
            f"'sampled' a whole multiple of integration.control_dt = {shown(control_dt)}"
        )


def _check_rotors(scenario: Scenario) -> None:
    """The rotor speed range is not empty, and the rotors can lift the vehicle at the largest mass of a
    sinusoidal or step ``[truth.mass]`` (a random walk is unbounded and not checked)."""
    given = scenario.vehicle.rotors
    if given.kind == "none":
        return
    if not given.speed_max > given.speed_min:
        raise ScenarioError(
            f"vehicle.rotors.speed_max = {shown(given.speed_max)}: expected > vehicle.rotors.speed_min "
            f"= {shown(given.speed_min)}"
        )
    for name, other in (("rise", "fall"), ("fall", "rise")):
        law = getattr(given, name)
        if law is not None and getattr(given, other) is None:
            raise ScenarioError(f"vehicle.rotors.{name} = {shown(law)}: expected vehicle.rotors.{other} with it")
        if law is not None and not any(law):
            raise ScenarioError(f"vehicle.rotors.{name} = {shown(law)}: expected a positive coefficient")
    thrust = lambda w: given.k_f * float(w) * w + given.k_f_linear * w  # inf, not OverflowError, at 1e300
    pushing = max(0.0, -given.k_f_linear / given.k_f)  # the thrust curve is negative below it
    if given.speed_min < pushing:
        raise ScenarioError(
            f"vehicle.rotors.speed_min = {shown(given.speed_min)}: expected >= -k_f_linear/k_f = "
            f"{pushing:.6g} rad/s, below which the thrust curve k_f w^2 + k_f_linear w is negative"
        )
    vehicle, mass = scenario.vehicle, scenario.truth.mass
    growth = {"sinusoid": lambda: abs(mass.amplitude), "step": lambda: mass.size, "knots": lambda: max(mass.values)}
    growth = growth.get(mass.kind, lambda: 0.0)()
    weight = vehicle.mass * (1.0 + max(0.0, growth)) * vehicle.gravity
    lift = 4.0 * thrust(given.speed_max)
    if lift <= weight:
        raise ScenarioError(
            f"vehicle.rotors.speed_max = {shown(given.speed_max)}: the rotors' most thrust, 4 (k_f "
            f"speed_max^2 + k_f_linear speed_max) = {lift:.4g} N, must exceed the heaviest weight of "
            f"[truth.mass], {weight:.4g} N"
        )


def _check_walks(scenario: Scenario) -> None:
    """A random walk of ``[truth.mass]`` or ``[truth.inertia]`` spans the run: its expansion holds on
    [0, horizon] only (``plant.signals.random_walk``; past it the variance falls again)."""
    duration = scenario.integration.duration
    for given in (scenario.truth.mass, scenario.truth.inertia):
        if given.kind == "random_walk" and given.horizon < duration:
            raise ScenarioError(
                f"{given.PATH}.horizon = {shown(given.horizon)}: the walk holds on [0, horizon] only; expected >= "
                f"integration.duration = {shown(duration)}"
            )


def _check_knots(scenario: Scenario) -> None:
    """Knots span a time interval: ``end > start`` wherever a kind ``knots`` has 2 knots or more."""
    for given in (scenario.truth.mass, scenario.truth.inertia, scenario.disturbance.force, scenario.disturbance.torque):
        if given.kind != "knots":
            continue
        lists = [given.values] if "values" in given.schema() else [given.value(axis) for axis in AXES]
        if max(len(values) for values in lists) > 1 and not given.end > given.start:
            raise ScenarioError(
                f"{given.PATH}.end = {shown(given.end)}: expected > {given.PATH}.start = {shown(given.start)} "
                "(the knots span [start, end])"
            )


def _check_window(scenario: Scenario) -> None:
    """The metrics window fits in the run."""
    duration, window = scenario.integration.duration, scenario.metrics.window
    if window > duration:
        raise ScenarioError(
            f"metrics.window = {shown(window)}: expected a number > 0 and <= integration.duration = {shown(duration)}"
        )


def _check_log_every(scenario: Scenario) -> None:
    """log_every divides the steps of the run."""
    integ, log_every = scenario.integration, scenario.output.log_every
    attitude, steps = periods(integ)
    n_steps = round(integ.duration / (attitude * steps if integ.mode == "sampled" else integ.dt))
    if n_steps % log_every:
        raise ScenarioError(f"output.log_every = {shown(log_every)}: must divide the {n_steps} steps of the run")


def _check_attitude(scenario: Scenario) -> None:
    """The fractional power c1/c2 lies in (0, 1); the initial attitude is a rotation."""
    att = scenario.controller.attitude
    c1, c2 = (part.key for part in qasmc_gains.ATTITUDE.power.ratio or ())
    if not att.value(c1) < att.value(c2):
        raise ScenarioError(
            f"controller.attitude.{c1} = {shown(att.value(c1))}: expected {c1} < {c2} = {shown(att.value(c2))} "
            f"(the power {c1}/{c2} must lie in (0, 1))"
        )
    init = scenario.initial
    q = init.quaternion
    if q is not None and math.hypot(*q) < 1e-12:
        raise ScenarioError(f"initial.quaternion = {shown(q)}: expected a quaternion of non-zero norm")
    axis = init.attitude_axis
    components = [axis] * 3 if isinstance(axis, (int, float)) else axis
    if q is None and math.hypot(*components) < 1e-12:
        raise ScenarioError(f"initial.attitude_axis = {shown(axis)}: expected a non-zero axis")


def _check_dispersed_gains(doc: dict) -> None:
    """A dispersed gain must be one of the scenario's law (``controller.kind``)."""
    kind = values(doc, "controller")["kind"]
    for path in KIND_DEFAULTS:
        group = path.split(".")[1:-1]
        owner = "controller." + group[1] if group[0] == "controller" else None
        if owner and section(doc, path).get("kind", "fixed") != "fixed" and owner not in LAW_SECTIONS[kind]:
            raise ScenarioError(
                f"{path} = {shown(section(doc, path))}: controller.kind = {shown(kind)} has no such gain; its "
                f"gains are in {', '.join(LAW_SECTIONS[kind])}"
            )


def _check_distributions(doc: dict) -> None:
    """Relations inside each ``[montecarlo.<group>.<parameter>]`` distribution (bounds in order, weights)."""
    for path in KIND_DEFAULTS:
        node = section(doc, path)
        kind = node.get("kind")
        if kind in ("uniform", "normal") and "low" in node and "high" in node:
            low, high = (np.broadcast_to(np.asarray(node[k], dtype=np.float64), (3,)) for k in ("low", "high"))
            strict = kind == "normal"
            if np.any(high <= low if strict else high < low):
                raise ScenarioError(
                    f"{path}.high = {shown(node['high'])}: expected {'>' if strict else '>='} "
                    f"{path}.low = {shown(node['low'])} in every component"
                )
        if kind == "choice" and "weights" in node:
            weights = node["weights"]
            if len(weights) != len(node["values"]) or sum(weights) <= 0.0:
                raise ScenarioError(
                    f"{path}.weights = {shown(weights)}: expected {len(node['values'])} numbers >= 0, "
                    f"one per value, not all zero"
                )


def relations(scenario: Scenario) -> Scenario:
    """``scenario``, after checking the relations between its keys (module docstring); a derived run
    (``Section.with_``) is checked by this alone, its keys by ``with_``."""
    _check_integration(scenario)
    _check_rotors(scenario)
    _check_window(scenario)
    _check_walks(scenario)
    _check_knots(scenario)
    _check_attitude(scenario)
    _check_log_every(scenario)
    return scenario


def validate(doc: dict, given_as: dict | None = None) -> Scenario:
    """The Scenario of a document; ScenarioError at the first key whose value is not accepted
    (module docstring), naming a key that a command-line option set as that option (``given_as``:
    ``{"montecarlo.samples": "--samples"}``). The one place a file's document is checked."""
    _check_tables(doc, given_as or {})
    _check_distributions(doc)
    _check_dispersed_gains(doc)
    return relations(typed.from_document(doc, given_as))
