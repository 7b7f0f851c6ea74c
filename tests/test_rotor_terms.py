"""The rotor model's optional terms (``jaxquad/plant/rotors.py``): thrust and drag-torque curves with a
linear term and the mixer's exact inversion of them, a motor with separate spin-up and spin-down laws,
the rotors' inertia and a linear drag, each against an identity or a closed-form solution, and their
scenario keys' one-line errors. The whole model against crazyflow's: ``test_crazyflow.py``."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq
from jaxquad.app import cli
from jaxquad.config import scenario
from jaxquad.math import quaternion as quat
from jaxquad.math.vector import Vector3
from jaxquad.plant import rotors
from jaxquad.plant.dynamics import Command, PlantState
from jaxquad.sim import open_loop
from jaxquad.sim.integrators import rk4_step

F64 = jnp.float64
RNG = np.random.RandomState(5)
# The cf2x preset's rotors (crazyflow's cf2x_L250, in rad/s).
CURVES = dict(k_f=2.2416943931103187e-08, k_f_linear=-5.139618793500024e-06, k_m=1.3306841290551622e-10)
CURVES_M = dict(k_m_linear=1.3468844635710025e-08)
LIMITS = dict(speed_min=879.4391389304116, speed_max=2431.150520565111)


def _model(**terms):
    base = dict(arm_length=0.046, time_constant=0.05, **LIMITS, k_f=CURVES["k_f"], k_m=CURVES["k_m"])
    return rotors.x_layout(**{**base, **terms}, dtype=F64)


CURVED = _model(k_f_linear=CURVES["k_f_linear"], **CURVES_M)


def test_speed_for_thrust_inverts_the_thrust_curve_with_its_linear_term():
    speeds = jnp.linspace(LIMITS["speed_min"], LIMITS["speed_max"], 101, dtype=F64)
    back = rotors.speed_for_thrust(CURVED, rotors.thrust(CURVED, speeds))
    np.testing.assert_allclose(np.asarray(back), np.asarray(speeds), rtol=1e-13)
    w = np.asarray(speeds)
    np.testing.assert_allclose(
        np.asarray(rotors.thrust(CURVED, speeds)), CURVES["k_f"] * w**2 + CURVES["k_f_linear"] * w, rtol=1e-15
    )


def test_hover_speed_with_the_linear_term_holds_the_weight():
    mass, g = jnp.asarray(0.0328, F64), jnp.asarray(9.81, F64)
    hover = rotors.hover_speed(CURVED, mass, g)
    at_hover = rotors.wrench(CURVED, jnp.full(4, hover, F64))
    np.testing.assert_allclose(float(at_hover.thrust), 0.0328 * 9.81, rtol=1e-14)
    np.testing.assert_allclose(np.asarray(at_hover.torque.stack()), 0.0, atol=1e-18)
    assert abs(float(hover) - 2012.42192979) < 1e-6  # the preset's comment: 19217.2 RPM


def test_the_mixer_inverts_the_curved_allocation_inside_the_limits():
    """Inside the limits the rotor thrusts A⁻¹ u come back through the thrust curve: thrust, roll and
    pitch exactly; yaw is allocated with k_m/k_f, so the curve's linear drag-torque terms (and the thrust
    curve's) make the yaw torque differ from it by Σ spin_i (k_m,1 − k_m k_f,1/k_f) w_i."""
    hover = float(rotors.hover_speed(CURVED, jnp.asarray(0.0328, F64), jnp.asarray(9.81, F64)))
    for _ in range(20):
        u = np.array([0.32, 0.0, 0.0, 0.0]) + RNG.uniform(-1, 1, 4) * np.array([0.02, 2e-4, 2e-4, 2e-5])
        command = Command(thrust=jnp.asarray(u[0]), torque=Vector3(*(jnp.asarray(v) for v in u[1:])))
        speeds, saturated = jax.jit(rotors.mix)(CURVED, command)
        assert float(saturated) == 0.0 and abs(float(speeds.mean()) / hover - 1.0) < 0.1
        forces = np.asarray(rotors.thrust(CURVED, speeds))
        np.testing.assert_allclose(np.asarray(rotors.allocation(CURVED)) @ forces, u, rtol=0, atol=1e-15)
        applied = rotors.wrench(CURVED, speeds)
        w = np.asarray(speeds)
        linear = CURVES_M["k_m_linear"] - CURVES["k_m"] * CURVES["k_f_linear"] / CURVES["k_f"]
        yaw = u[3] + np.dot([1.0, -1.0, 1.0, -1.0], linear * w)
        np.testing.assert_allclose(float(applied.torque.z), yaw, rtol=1e-10)


def test_spin_up_and_spin_down_follow_their_closed_form_laws():
    """ẇ = a (c − w) with rise = (a, 0): w = c + (w0 − c) e^{−a t}; ẇ = b (c² − w²) with fall = (0, b):
    w = c (1 + K e^{−2bct})/(1 − K e^{−2bct}), K = (w0 − c)/(w0 + c); RK4 at 1 ms over 0.5 s (its
    truncation error: 2.5e-12 relative, measured)."""
    a, b, c = 7.355623702172756, 0.002334216970253562, 2000.0
    model = _model(rise=(a, 0.0), fall=(0.0, b))
    t = 1e-3 * np.arange(501)

    def flown(w0):
        def step(w, k):
            field = lambda w, t: (rotors.motor_rate(model, w, jnp.full(4, c, F64)), None)
            w = rk4_step(field, w, k * 1e-3, 1e-3)[0]
            return w, w

        _, ws = jax.lax.scan(step, jnp.full(4, w0, F64), jnp.arange(500.0, dtype=F64))
        return np.concatenate([[w0], np.asarray(ws[:, 0])])

    np.testing.assert_allclose(flown(1500.0), c + (1500.0 - c) * np.exp(-a * t), rtol=1e-10)
    k = (2300.0 - c) / (2300.0 + c)
    decay = k * np.exp(-2.0 * b * c * t)
    np.testing.assert_allclose(flown(2300.0), c * (1 + decay) / (1 - decay), rtol=1e-10)


def test_equal_linear_rise_and_fall_are_the_first_order_motor():
    speeds, command = jnp.asarray([1000.0, 2000.0, 1500.0, 2400.0], F64), jnp.asarray([1200.0, 1800.0, 1500.0, 900.0])
    first_order = rotors.motor_rate(_model(time_constant=0.072), speeds, command)
    laws = rotors.motor_rate(_model(rise=(1 / 0.072, 0.0), fall=(1 / 0.072, 0.0)), speeds, command)
    np.testing.assert_allclose(np.asarray(laws), np.asarray(first_order), rtol=1e-15, atol=1e-12)


def test_the_rotors_inertia_conserves_the_angular_momentum_of_body_and_rotors():
    """With no thrust moment and no drag torque (arm and k_m ≈ 0), the motors' torques are internal:
    R (J ω + h), h = −I_r Σ spin_i w_i e_z (the rotors' spin about −z_B for spin +1), stays constant
    in {I} while the rotors speed up and slow down apart and the body tumbles."""
    setup = scenario.build(jq.load(["cf2x"]).with_({"truth.mass.amplitude": 0.0, "truth.inertia.amplitude": 0.0}), F64)
    model = rotors.x_layout(
        1e-12, 2.2e-8, 1e-30, 0.05, 0.0, 3000.0, F64, inertia=3.452e-8, rise=(7.0, 0.0), fall=(0.0, 0.002)
    )
    plant = setup.plant._replace(rotors=model, disturbance=None)
    x0 = PlantState(
        pos=Vector3.full(0.0, F64),
        vel=Vector3.full(0.0, F64),
        quat=quat.from_axis_angle(Vector3.from_array(jnp.asarray([0.3, 1.0, -0.2], F64)), jnp.asarray(0.4, F64)),
        omega=Vector3.from_array(jnp.asarray([3.0, -2.0, 1.0], F64)),
        rotor_speed=jnp.asarray([2000.0, 1500.0, 1800.0, 1200.0], F64),
    )
    t = 1e-3 * np.arange(1000)[:, None]
    commands = jnp.asarray(1800.0 + 600.0 * np.sin(2 * np.pi * np.array([1.1, 1.7, 2.3, 3.1]) * t), F64)
    states = open_loop.fly(plant, x0, commands, 1e-3)
    inertia = np.asarray(setup.plant.vehicle.inertia.stack())
    omega = np.asarray(states.omega.stack())
    h_z = -3.452e-8 * np.asarray(states.rotor_speed) @ np.array([1.0, -1.0, 1.0, -1.0])
    body = inertia * omega + np.stack([np.zeros_like(h_z), np.zeros_like(h_z), h_z], axis=1)
    world = np.einsum("nij,nj->ni", np.asarray(quat.rotation_matrix(states.quat)), body)
    assert np.ptp(h_z) > 0.5 * np.abs(inertia[2] * omega[0, 2])  # the rotors' momentum changes a lot
    np.testing.assert_allclose(
        world, np.broadcast_to(world[0], world.shape), rtol=0, atol=1e-9 * np.abs(world[0]).max()
    )


def test_linear_drag_is_minus_d_v_in_the_body_axes():
    q = quat.from_axis_angle(Vector3.from_array(jnp.asarray([0.2, -0.7, 0.4], F64)), jnp.asarray(1.1, F64))
    v = Vector3.from_array(jnp.asarray([1.5, -0.4, 0.8], F64))
    isotropic = rotors.drag_force(_model(drag=(0.02, 0.02, 0.02)), q, v)
    np.testing.assert_allclose(np.asarray(isotropic.stack()), -0.02 * np.asarray(v.stack()), rtol=1e-14)
    along_z = quat.rotate(q, Vector3.from_array(jnp.asarray([0.0, 0.0, 2.0], F64)))  # 2 m/s along z_B
    force = rotors.drag_force(_model(drag=(0.01, 0.02, 0.03)), q, along_z)
    np.testing.assert_allclose(np.asarray(force.stack()), -0.03 * np.asarray(along_z.stack()), rtol=1e-14)


def test_a_term_of_size_zero_is_left_out():
    setup = scenario.build(jq.load(["crazyflie"]), F64)
    model = setup.plant.rotors
    assert all(getattr(model, name) is None for name in ("k_f_linear", "k_m_linear", "rise", "fall", "inertia", "drag"))
    cf2x = scenario.build(jq.load(["cf2x"]), F64).plant.rotors
    assert all(
        getattr(cf2x, name) is not None for name in ("k_f_linear", "k_m_linear", "rise", "fall", "inertia", "drag")
    )


@pytest.mark.parametrize(
    "sets, line",
    [
        (
            ["vehicle.rotors.rise=[5.0, 0.0]"],
            "jaxquad simulate: error: vehicle.rotors.rise = [5.0, 0.0]: expected vehicle.rotors.fall with it",
        ),
        (
            ["vehicle.rotors.rise=[5.0, 0.0]", "vehicle.rotors.fall=[0.0, 0.0]"],
            "jaxquad simulate: error: vehicle.rotors.fall = [0.0, 0.0]: expected a positive coefficient",
        ),
        (
            ["vehicle.rotors.k_f_linear=-2e-5"],
            "jaxquad simulate: error: vehicle.rotors.speed_min = 0.0: expected >= -k_f_linear/k_f = 869.565 rad/s, "
            "below which the thrust curve k_f w^2 + k_f_linear w is negative",
        ),
    ],
)
def test_bad_rotor_terms_are_one_line_before_anything_is_traced(sets, line, tmp_path, capsys):
    argv = ["simulate", "--config", "crazyflie", "--out", str(tmp_path / "run")]
    for item in sets:
        argv += ["--set", item]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(line) and "\n" not in err, err


def test_the_cf2x_preset_flies_its_figure8_without_a_divergence():
    """The preset at its firmware's rates for 10 s (float64): within its motor limits, tracking to the
    drag-limited error that docs/vehicles.md reports (crazyflow's linear drag, 0.5 m/s² at 1.1 m/s,
    which the QABC law has no term for)."""
    setup = scenario.build(jq.load(["cf2x"]).with_({"integration.duration": 10.0, "metrics.window": 5.0}), F64)
    assert (setup.config.control_substeps, setup.config.attitude_steps) == (2, 5)
    result = jq.Simulator(setup.controller, dataclasses.replace(setup.config)).run(
        setup.gains, setup.plant, setup.reference, setup.x0
    )
    metrics = result.metrics
    assert not bool(metrics.diverged) and float(metrics.saturation_fraction) == 0.0
    assert 0.05 < float(metrics.pos_rms_window) < 0.25
