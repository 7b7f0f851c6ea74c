"""Real-vehicle features: the Crazyflie, cf2x and Lee presets fly, rotor saturation, motor lag,
sampled-data control and its delay, and the validation of their scenario keys.

The presets (``jaxquad/config/scenarios/crazyflie.toml``, ``cf2x.toml``, ``lee434.toml``) are flown for
a short horizon in their own loop (the Crazyflies' position loop at 100 Hz and attitude loop at
500 Hz, lee434's both at 500 Hz; a one-period delay, measurement noise, rotor limits). The three cases
of each (hover, its figure-8, the figure-8 at ``FAST`` times the rate) are flown by one compiled
rollout per loop and rotor model, under the loosest divergence bounds of the presets; each preset's
own bounds are then checked on the logged trajectory.
"""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad import trajectories
from jaxquad.config import laws, scenario
from jaxquad.controllers.base import Controller, Diagnostics, Loops
from jaxquad.math import quaternion as quat
from jaxquad.math.vector import Vector3
from jaxquad.plant import rotors, truth_model
from jaxquad.plant.dynamics import Command, PlantState
from jaxquad.sim.metrics import named_arrays
from jaxquad.sim.rollout import Plant, Simulator

F64 = jnp.float64
PRESETS = ("crazyflie", "cf2x", "lee434")
HORIZON = 4.0  # [s] of the preset runs
FAST = 3.0  # the saturating case flies the preset's figure-8 at this multiple of its angular rate
TRACKING_BOUND = {"crazyflie": 0.05, "cf2x": 0.3, "lee434": 0.1}  # [m] on ||p - p_d|| over the last second


def _stack(items):
    return jax.tree.map(lambda *xs: jnp.stack(xs), *items)


def _row(tree, i):
    return jax.tree.map(lambda a: np.asarray(a)[i], tree)


def _cases(loaded, setup):
    """(reference, x0) of the hover, figure-8 and fast figure-8 cases of a preset."""
    ref = loaded.reference
    center, (a, b), rate = ref.center, ref.size, ref.angular_rate
    zero = Vector3.full(0.0, F64)
    hover = (trajectories.setpoint(center, dtype=F64), setup.x0._replace(vel=zero))
    fast_rate = FAST * rate
    fast_vel = Vector3(*(jnp.asarray(v, F64) for v in (a * fast_rate, 2.0 * b * fast_rate, 0.0)))
    fast = (trajectories.figure8(center, (a, b), fast_rate, dtype=F64), setup.x0._replace(vel=fast_vel))
    return {"hover": hover, "figure8": (setup.reference, setup.x0), "fast": fast}


@pytest.fixture(scope="module")
def presets():
    """``{name: (scenario, setup)}`` of the two presets, in float64."""
    out = {}
    for name in PRESETS:
        loaded = scenario.load(name)
        out[name] = (loaded, scenario.build(loaded, F64))
    return out


OPTION_KEYS = {
    "controller.position": ("law", "attitude_command", "max_tilt_deg", "vertical_margin"),
    "controller.attitude": ("surface", "rho_patch", "switching"),
}


def _law_with_the_vehicle_in_its_gains(loaded) -> Controller:
    """The scenario's law (``laws.LAWS``, its static options from ``loaded``) with the nominal vehicle
    passed as data, in gains ``(vehicle, gains)``: presets of different m0, J0, g share one compiled
    rollout (per loop: the loops apart too)."""
    law = laws.LAWS[loaded.controller.kind]
    build = lambda vehicle: law.build(loaded.section, vehicle, F64)[0]
    return Controller(
        init=lambda g: build(g[0]).init(g[1]),
        step=lambda g, state, x, ref, t: build(g[0]).step(g[1], state, x, ref, t),
        loops=Loops(
            outer=lambda g, state, x, ref, t: build(g[0]).loops.outer(g[1], state, x, ref, t),
            inner=lambda g, state, x, held: build(g[0]).loops.inner(g[1], state, x, held),
        ),
    )


@pytest.fixture(scope="module")
def flights(presets):
    """``{(preset, case): (trajectory as NumPy arrays, metrics as NumPy arrays)}`` over ``HORIZON``:
    the nine cases, flown by one compiled rollout per loop and rotor model (the presets' rates and
    rotor terms differ)."""
    docs = [doc for doc, _ in presets.values()]
    configs = [setup.config for _, setup in presets.values()]
    loop = {(c.dt, c.delay_steps, c.mode, c.integrator, c.mixer_smoothing) for c in configs}
    assert len(loop) == 1  # the presets fly the same plant step, delay and mixer
    for section, keys in OPTION_KEYS.items():  # and the same law with the same static options
        assert len({tuple(doc.section(section).value(k) for k in keys) for doc in docs}) == 1
    assert len({doc.controller.kind for doc in docs}) == 1
    bounds = dict(
        duration=HORIZON,
        log_every=1,
        metrics_window=1.0,
        settle_time=HORIZON - 1.0,
        max_position_error=max(c.max_position_error for c in configs),
        max_speed=max(c.max_speed for c in configs),
        max_rate=max(c.max_rate for c in configs),
    )
    law = _law_with_the_vehicle_in_its_gains(docs[0])
    sims = {}  # (control_substeps, attitude_steps, the rotor model's terms) -> Simulator
    out = {}
    for name, (doc, setup) in presets.items():
        rates = (setup.config.control_substeps, setup.config.attitude_steps, jax.tree.structure(setup.plant.rotors))
        if rates not in sims:
            sims[rates] = Simulator(law, dataclasses.replace(setup.config, **bounds))
        for case, (ref, x0) in _cases(doc, setup).items():
            result = sims[rates].run((setup.plant.vehicle, setup.gains), setup.plant, ref, x0)
            out[name, case] = (named_arrays(result.trajectory), named_arrays(result.metrics))
    assert [sim.compilations for sim in sims.values()] == [1] * len(sims)
    return out


# --- the presets -------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", PRESETS)
def test_preset_starts_at_hover_and_can_lift_what_its_reference_needs(presets, name):
    """Four rotors at the hover speed w_h = √(m0 g / (4 k_f)) give the wrench (m0 g, 0): the speed each
    preset starts at. At speed_max they give more thrust than flying the reference needs at the true
    mass anywhere in the run, max_t m(t) ‖a_d(t) − g e3‖ (NED: e3 down)."""
    _, setup = presets[name]
    vehicle, model, truth = setup.plant.vehicle, setup.plant.rotors, setup.plant.truth
    hover = rotors.hover_speed(model, vehicle.mass, vehicle.gravity)
    at_hover = rotors.wrench(model, jnp.full(4, hover, F64))
    np.testing.assert_allclose(float(at_hover.thrust), float(vehicle.mass * vehicle.gravity), rtol=1e-14)
    np.testing.assert_allclose(np.asarray(at_hover.torque.stack()), 0.0, rtol=0, atol=1e-14 * float(at_hover.thrust))
    np.testing.assert_allclose(np.asarray(setup.x0.rotor_speed), np.full(4, float(hover)), rtol=1e-15)

    def needed_thrust(t):
        mass = truth_model.true_parameters(truth, vehicle.mass, vehicle.inertia, t)[0]
        _, _, acc = trajectories.time_derivatives(lambda s: trajectories.position(setup.reference, s), t, 2)
        return mass * jnp.linalg.norm(acc.stack() - jnp.stack([0.0 * t, 0.0 * t, vehicle.gravity]))

    times = jnp.linspace(0.0, setup.config.duration, 4001, dtype=F64)
    needed = float(jnp.max(jax.jit(jax.vmap(needed_thrust))(times)))
    full = float(rotors.wrench(model, jnp.full(4, model.speed_max, F64)).thrust)
    assert needed > float(vehicle.mass * vehicle.gravity)  # the reference and the mass demand more than hover
    assert full > needed, (full, needed)


def test_lee_allocation_is_lees_up_to_the_spin_direction(presets):
    """Lee et al. (2010): [f; M] = [[1, 1, 1, 1], [0, -d, 0, d], [d, 0, -d, 0], [-c, c, -c, c]] f_rotor."""
    rotor_model = presets["lee434"][1].plant.rotors
    d, c = 0.315, 8.004e-4
    lee = np.array([[1, 1, 1, 1], [0, -d, 0, d], [d, 0, -d, 0], [-c, c, -c, c]])
    np.testing.assert_allclose(
        np.asarray(rotors.allocation(rotor_model)), lee * np.array([[1], [1], [1], [-1]]), rtol=1e-12, atol=1e-15
    )


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("case", ["hover", "figure8"])
def test_preset_hovers_and_tracks_within_its_motor_limits(presets, flights, name, case):
    _, setup = presets[name]
    traj, metrics = flights[name, case]
    limits, config = setup.plant.rotors, setup.config
    assert not metrics["diverged"]
    assert np.all(np.isfinite(traj["pos"]))
    speeds = traj["rotor_speed"]
    assert speeds.min() >= float(limits.speed_min) and speeds.max() <= float(limits.speed_max)
    assert metrics["saturation_fraction"] < 0.02
    error = np.linalg.norm(traj["pos"] - traj["pos_des"], axis=1)
    assert error.max() < config.max_position_error  # the preset's own divergence bounds
    assert np.linalg.norm(traj["vel"], axis=1).max() < config.max_speed
    assert np.linalg.norm(traj["omega"], axis=1).max() < config.max_rate
    assert error[traj["t"] >= HORIZON - 1.0].max() < TRACKING_BOUND[name]


@pytest.mark.parametrize("name", PRESETS)
def test_too_fast_a_figure8_saturates_the_rotors_cleanly(presets, flights, name):
    _, setup = presets[name]
    limits = setup.plant.rotors
    traj, metrics = flights[name, "fast"]
    assert metrics["saturation_fraction"] > 0.0
    rows = np.concatenate([np.reshape(v, (v.shape[0], -1)) for v in traj.values()], axis=1)
    finite = np.all(np.isfinite(rows), axis=1)
    if metrics["diverged"]:  # finite up to the flagged step, NaN after it
        last = int(round(float(metrics["diverge_time"]) / setup.config.step))
        assert finite[: last + 1].all() and np.isnan(rows[last + 1 :]).all()
    else:
        assert finite.all()
    assert traj["saturated"][finite].max() == 1.0
    speeds = traj["rotor_speed"][finite]
    assert speeds.min() >= float(limits.speed_min) and speeds.max() <= float(limits.speed_max) * (1.0 + 1e-12)


# --- an open-loop controller: the command depends on time only ---------------------------------------


def _open_loop() -> Controller:
    """Thrust ``thrust (1 + wobble sin 40s)`` and torque ``torque (sin 30s, cos 20s, sin 50s)`` at
    ``s = max(t - shift, 0)``; ``gains = {"thrust", "wobble", "torque", "shift"}`` (() arrays). No state."""

    def step(gains, state, x, ref, t):
        s = jnp.maximum(t - gains["shift"], 0.0)
        thrust = gains["thrust"] * (1.0 + gains["wobble"] * jnp.sin(40.0 * s))
        torque = Vector3(jnp.sin(30.0 * s), jnp.cos(20.0 * s), jnp.sin(50.0 * s)) * gains["torque"]
        zero = Vector3.full(0.0, t.dtype)
        one = jnp.ones((), t.dtype)
        level = quat.Quaternion(one, zero.x, zero.y, zero.z)
        diagnostics = Diagnostics(
            pos_des=trajectories.position(ref, t),
            quat_des=level,
            omega_des=zero,
            surface=zero,
            guard=jnp.zeros((), t.dtype),
        )
        return Command(thrust=thrust, torque=torque), (), diagnostics

    return Controller(init=lambda gains: (), step=step)


def _gains(thrust, wobble=0.0, torque=0.0, shift=0.0):
    pairs = (("thrust", thrust), ("wobble", wobble), ("torque", torque), ("shift", shift))
    return {k: jnp.asarray(v, F64) for k, v in pairs}


def _at_rest(point, rotor_speed=None):
    zero = Vector3.full(0.0, F64)
    one = jnp.ones((), F64)
    return PlantState(
        pos=Vector3(*(jnp.asarray(p, F64) for p in point)),
        vel=zero,
        quat=quat.Quaternion(one, zero.x, zero.y, zero.z),
        omega=zero,
        rotor_speed=rotor_speed,
    )


def test_rotor_speeds_follow_the_motor_time_constant(presets):
    """From rest at the hover point with the speeds off hover and the hover wrench commanded, each
    logged speed is w_h + (w0 - w_h) e^{-t/tau}, for the preset's tau and for tau/2."""
    _, setup = presets["crazyflie"]
    vehicle, model = setup.plant.vehicle, setup.plant.rotors
    tau = float(model.time_constant)
    config = dataclasses.replace(
        setup.config,
        duration=0.3,
        log_every=1,
        delay_steps=0,
        attitude_steps=1,  # the open-loop law has no loops apart
        max_position_error=1e6,
        max_speed=1e6,
        max_rate=1e6,
    )
    hover = float(rotors.hover_speed(model, vehicle.mass, vehicle.gravity))
    w0 = hover * np.array([0.5, 1.3, 0.8, 1.1])
    plants = [
        Plant(vehicle, setup.plant.truth, rotors=model._replace(time_constant=jnp.asarray(t, F64)))
        for t in (tau, tau / 2.0)
    ]
    x0 = _at_rest((0.0, 0.0, -1.0), jnp.asarray(w0, F64))
    sim = Simulator(_open_loop(), config, batch_axes=("plant",))
    traj = sim.run_batch(_gains(vehicle.mass * vehicle.gravity), _stack(plants), setup.reference, x0).trajectory
    t = np.asarray(traj.t[0])[:, None]
    for i, time_constant in enumerate((tau, tau / 2.0)):
        exact = hover + (w0 - hover) * np.exp(-t / time_constant)
        np.testing.assert_allclose(np.asarray(traj.rotor_speed[i]), exact, rtol=0, atol=1e-6 * hover)
    # The time to come within 5 % of the initial offset (3 tau) halves with tau.
    settle = [
        t[np.argmax(np.all(np.abs(np.asarray(traj.rotor_speed[i]) - hover) <= 0.05 * np.abs(w0 - hover), axis=1)), 0]
        for i in range(2)
    ]
    np.testing.assert_allclose(settle, [3.0 * tau, 1.5 * tau], atol=0.0021)
    np.testing.assert_allclose(settle[0] / settle[1], 2.0, rtol=0.03)


def test_a_delay_applies_the_command_of_n_periods_earlier(paper_setup):
    """delay = n control periods: the logged (applied) thrust and torque at step k are the undelayed
    run's at step k - n (and the command of t = 0 for k < n), and the vehicle flies as it would under
    the open-loop command shifted by n periods."""
    n, substeps, dt = 3, 2, 1e-3
    vehicle = paper_setup.plant.vehicle
    plant = Plant(vehicle, paper_setup.plant.truth)
    base = dataclasses.replace(
        paper_setup.config, mode="sampled", dt=dt, control_substeps=substeps, duration=0.2, log_every=1, delay_steps=0
    )
    period = dt * substeps
    weight = vehicle.mass * vehicle.gravity
    gains = _stack([_gains(weight, 0.2, 0.5), _gains(weight, 0.2, 0.5, n * period)])
    x0 = _at_rest((0.0, 0.0, -3.0))
    plain = (
        Simulator(_open_loop(), base, batch_axes=("gains",))
        .run_batch(gains, plant, paper_setup.reference, x0)
        .trajectory
    )
    delayed = (
        Simulator(_open_loop(), dataclasses.replace(base, delay_steps=n))
        .run(_row(gains, 0), plant, paper_setup.reference, x0)
        .trajectory
    )
    for name in ("thrust", "torque"):
        now, undelayed = np.asarray(getattr(delayed, name)), np.asarray(getattr(plain, name))[0]
        np.testing.assert_allclose(now[n:], undelayed[:-n], rtol=1e-14, atol=0, err_msg=name)
        np.testing.assert_allclose(
            now[:n], np.broadcast_to(undelayed[0], now[:n].shape), rtol=1e-14, atol=0, err_msg=name
        )
    assert np.abs(np.asarray(delayed.thrust) - np.asarray(plain.thrust)[0]).max() > 0.1  # the delay acts
    for name in ("pos", "vel", "quat", "omega"):  # the plant flew the shifted command
        np.testing.assert_allclose(
            np.asarray(getattr(delayed, name)),
            np.asarray(getattr(plain, name))[1],
            rtol=1e-10,
            atol=1e-12,
            err_msg=name,
        )


# --- sampled-data control at the integration rate ----------------------------------------------------


def test_sampled_control_at_the_integration_rate_converges_to_the_continuous_loop():
    """``mode = "sampled"`` with control_dt = dt holds the command over each RK4 step and advances the
    controller state by forward Euler, an O(dt) change of the continuous loop: on the paper scenario
    (flown by the cascaded PID, a law with an internal state that compiles fast), the distance of the
    state at a common time from the continuous loop's halves with dt."""
    setup = scenario.build(scenario.load(None, ["controller.kind=pid"]), F64)
    duration, h = 0.5, 0.005
    base = dataclasses.replace(setup.config, duration=duration, log_every=1)

    def state_at(config, when):
        traj = Simulator(setup.controller, config).run(setup.gains, setup.plant, setup.reference, setup.x0).trajectory
        k = int(round(when / config.step))
        return np.concatenate(
            [np.ravel(np.asarray(getattr(traj, f))[k]) for f in ("pos", "vel", "quat", "omega")]
            + [np.ravel(np.asarray(traj.estimates.integral)[k])]
        )

    when = duration - h
    exact = state_at(dataclasses.replace(base, mode="continuous", dt=h / 4), when)
    distance = [
        np.linalg.norm(
            state_at(dataclasses.replace(base, mode="sampled", dt=step, control_substeps=1, delay_steps=0), when)
            - exact
        )
        for step in (h, h / 2)
    ]
    assert 1.6 < distance[0] / distance[1] < 2.6, distance


# --- bad input ----------------------------------------------------------------------------------------


def _hover_speed(loaded) -> float:
    """√(m0 g / (4 k_f)) [rad/s] of a scenario."""
    veh, rotor = loaded.vehicle, loaded.vehicle.rotors
    return math.sqrt(veh.mass * veh.gravity / (4.0 * rotor.k_f))


BAD_INPUT = {  # (base scenario, key, its refused value as a function of the base's Scenario)
    "delay_between_control_periods": ("crazyflie", "integration.delay", lambda base: 1.5 * base.integration.control_dt),
    "delay_in_continuous_mode": (None, "integration.delay", lambda base: 0.002),
    "rotors_below_hover": ("crazyflie", "vehicle.rotors.speed_max", lambda base: 0.95 * _hover_speed(base)),
    "rotors_below_hover_at_the_largest_mass": (  # lift m0, not m0 (1 + amplitude)
        "crazyflie",
        "vehicle.rotors.speed_max",
        lambda base: _hover_speed(base) * math.sqrt(1.0 + 0.5 * base.truth.mass.amplitude),
    ),
    "lee_rotors_below_hover": ("lee434", "vehicle.rotors.speed_max", lambda base: 0.95 * _hover_speed(base)),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUT))
def test_bad_delay_and_too_slow_rotors_are_refused_by_name(case):
    base, key, refused = BAD_INPUT[case]
    value = refused(scenario.load(base))
    with pytest.raises(scenario.ScenarioError) as err:
        scenario.load(base, [f"{key}={value!r}"])  # validation only: nothing is built, traced or compiled
    message = str(err.value)
    assert message.startswith(f"{key} = {value!r}") and "\n" not in message


def test_the_cli_refuses_a_bad_delay_in_one_line(capsys):
    from jaxquad.app import cli

    assert cli.main(["simulate", "--config", "crazyflie", "--set", "integration.delay=0.003"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "integration.delay" in lines[0]


def test_the_presets_load_by_name_and_build_their_sampled_loop(presets):
    """Each preset loads by its name and builds the sampled-data loop its file asks for: a control period
    of ``control_substeps`` plant steps equal to ``control_dt``, and a delay of whole periods equal to ``delay``."""
    assert set(PRESETS) <= set(scenario.builtin_names())
    for name, (doc, setup) in presets.items():
        integration, config = doc.integration, setup.config
        assert doc.name == name and config.mode == "sampled" and config.delay_steps >= 1
        period = config.dt * config.control_substeps
        assert math.isclose(period, integration.control_dt)
        assert math.isclose(config.delay_steps * period, integration.delay)
