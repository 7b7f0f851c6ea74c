"""The ``cf2x`` preset's plant against crazyflow's own dynamics of its cf2x_L250, on the same open-loop
rotor commands over 2 s (``benchmarks/crazyflow_dynamics.py``, run in crazyflow's own virtual
environment, which ``benchmarks/crazyflow_env.py`` makes on first use in the user's cache; skipped,
with the reason, only where it cannot be made).

The commands sweep each rotor around 1.01 times the hover speed (±0.4 %, 1.3–2.9 Hz, so every motor
speeds up and slows down and the vehicle climbs, rolls, pitches and yaws: up to 26° of tilt and 3 m/s
in the 2 s, clear of crazyflow's floor) from a state with a velocity and a body rate, so that every
term of crazyflow's model acts: the linear terms of its thrust and torque curves, its motor's
spin-up and spin-down laws, the rotors' gyroscopic and reaction torques and the drag.
crazyflow's frames (z-up world, FLU body, quaternion scalar last) and RPM map onto jaxquad's (NED, FRD,
scalar first, rad/s) by the half turn P = diag(1, −1, −1) about x: p, v, ω ↦ P p, P v, P ω and
(x, y, z, w) ↦ (w, x, −y, −z).

* Against crazyflow's vector field stepped by jaxquad's scheme (classical RK4, the quaternion
  renormalised): the models are the same, so the states agree to round-off. Tolerance ``ROUND_OFF``,
  relative to each state's scale (measured after the 2000 steps: 1.5e-12 position, 2.8e-12 velocity,
  2.5e-13 quaternion, 4.5e-13 body rate, 1.6e-15 rotor speed).
* Against crazyflow's ``Sim``: its RK4 advances the attitude by the exponential of the stages' mean
  body rate, a second-order step, so its attitude, and through the thrust's direction the position
  and velocity, differ from jaxquad's fourth-order one by O(dt²) (measured: 7.0e-8 m, 6.2e-8 m/s,
  6.3e-9 in the quaternion at dt = 1 ms; 4.0× less at 0.5 ms). The body rate and the rotor speeds do
  not depend on the attitude and agree to round-off (4.6e-13 rad/s, 3.2e-12 rad/s). ``SCHEMES``
  bounds each, absolute, with a margin of about 3× (30× for the round-off ones).
"""

import math
import subprocess
import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

import jaxquad as jq
from jaxquad.config import scenario
from jaxquad.math import quaternion as quat
from jaxquad.math.vector import Vector3
from jaxquad.plant import rotors
from jaxquad.plant.dynamics import PlantState
from jaxquad.sim import open_loop

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"
sys.path.insert(0, str(BENCHMARKS))
import crazyflow_env  # noqa: E402

F64 = jnp.float64
DT, STEPS = 1e-3, 2000  # [s], 2 s
RPM = 60.0 / (2.0 * math.pi)  # RPM per rad/s
P = np.array([1.0, -1.0, -1.0])  # the half turn about x between the two frames
ROUND_OFF = 1e-11  # relative to each state's scale
SCALES = {"pos": 1.0, "vel": 1.0, "quat": 1.0, "omega": 1.0, "rotor_speed": 2000.0}  # [m, m/s, -, rad/s, rad/s]
SCHEMES = {"pos": 2e-7, "vel": 2e-7, "quat": 2e-8, "omega": 1e-11, "rotor_speed": 1e-10}  # absolute, in those units


@pytest.fixture(scope="module")
def setup():
    """The cf2x preset with its mass and inertia constant (crazyflow's are)."""
    fixed = {"truth.mass.amplitude": 0.0, "truth.inertia.amplitude": 0.0}
    return scenario.build(jq.load(["cf2x"]).with_(fixed), F64)


def _flight(setup):
    """x0 (PlantState) and the commands (N, 4) [rad/s]: each rotor swept around the hover speed."""
    model, vehicle = setup.plant.rotors, setup.plant.vehicle
    hover = float(rotors.hover_speed(model, vehicle.mass, vehicle.gravity))
    t = DT * np.arange(STEPS)[:, None]
    frequency, phase = np.array([1.3, 1.9, 2.3, 2.9]), np.array([0.0, 1.0, 2.0, 3.0])
    commands_rpm = hover * RPM * (1.01 + 0.004 * np.sin(2.0 * math.pi * frequency * t + phase))
    x0 = PlantState(
        pos=Vector3.from_array(jnp.asarray([0.1, -0.2, -2.0], F64)),
        vel=Vector3.from_array(jnp.asarray([0.4, -0.3, 0.1], F64)),
        quat=quat.from_axis_angle(Vector3.from_array(jnp.asarray([1.0, -0.5, 0.3], F64)), jnp.asarray(0.03, F64)),
        omega=Vector3.from_array(jnp.asarray([0.1, -0.1, 0.2], F64)),
        rotor_speed=jnp.asarray(hover * np.array([1.004, 0.996, 1.002, 0.998]), F64),
    )
    return x0, commands_rpm


def _to_crazyflow(x: PlantState) -> dict:
    q = np.asarray(x.quat.stack())
    return {
        "pos": P * np.asarray(x.pos.stack()),
        "quat": np.array([q[1], -q[2], -q[3], q[0]]),
        "vel": P * np.asarray(x.vel.stack()),
        "ang_vel": P * np.asarray(x.omega.stack()),
        "rotor_vel": RPM * np.asarray(x.rotor_speed),
    }


def _from_crazyflow(rows: np.ndarray) -> dict:
    """Rows [pos, quat (x, y, z, w), vel, ang_vel, rotor_vel] in crazyflow's frames -> jaxquad's, by name."""
    q = rows[:, 3:7]
    return {
        "pos": P * rows[:, 0:3],
        "quat": np.stack([q[:, 3], q[:, 0], -q[:, 1], -q[:, 2]], axis=1),
        "vel": P * rows[:, 7:10],
        "omega": P * rows[:, 10:13],
        "rotor_speed": rows[:, 13:17] / RPM,
    }


@pytest.fixture(scope="module")
def flights(setup, tmp_path_factory):
    """``(jaxquad's states, crazyflow's field flight, crazyflow's Sim flight)``, each {name: (N + 1, k)}."""
    try:
        python = crazyflow_env.python(log=lambda line: None)
    except (OSError, subprocess.CalledProcessError) as err:
        pytest.skip(f"crazyflow's environment ({crazyflow_env.REQUIREMENT}) could not be made: {err}")
    x0, commands_rpm = _flight(setup)
    folder = tmp_path_factory.mktemp("crazyflow")
    np.savez(folder / "in.npz", commands=commands_rpm, dt=DT, **_to_crazyflow(x0))
    script = BENCHMARKS / "crazyflow_dynamics.py"
    subprocess.run([str(python), str(script), "in.npz", "out.npz"], cwd=folder, check=True, capture_output=True)
    peer = np.load(folder / "out.npz")
    ours = open_loop.fly(setup.plant, x0, jnp.asarray(commands_rpm / RPM, F64), DT)
    ours = {
        "pos": np.asarray(ours.pos.stack()),
        "quat": np.asarray(ours.quat.stack()),
        "vel": np.asarray(ours.vel.stack()),
        "omega": np.asarray(ours.omega.stack()),
        "rotor_speed": np.asarray(ours.rotor_speed),
    }
    return ours, _from_crazyflow(peer["field"]), _from_crazyflow(peer["sim"])


def test_the_flight_exercises_every_term_of_crazyflows_model(flights):
    ours, _, _ = flights
    speeds = ours["rotor_speed"]
    rising = np.diff(speeds, axis=0) > 0
    assert rising.any(axis=0).all() and (~rising).any(axis=0).all()  # spin-up and spin-down on every motor
    assert np.abs(ours["omega"]).max(axis=0).min() > 0.2  # it rolls, pitches and yaws [rad/s]
    assert np.linalg.norm(ours["vel"], axis=1).min() > 0.3  # the drag acts throughout [m/s]
    assert ours["pos"][:, 2].max() < -1.0  # 1 m above crazyflow's floor (which its Sim clips to)


@pytest.mark.parametrize("name", sorted(SCALES))
def test_the_plant_is_crazyflows_vector_field_to_round_off(flights, name):
    ours, field, _ = flights
    error = np.abs(ours[name] - field[name]).max() / SCALES[name]
    assert error < ROUND_OFF, f"{name}: {error:.3g}"


@pytest.mark.parametrize("name", sorted(SCALES))
def test_the_plant_is_crazyflows_sim_to_the_difference_of_the_schemes(flights, name):
    ours, _, sim = flights
    error = np.abs(ours[name] - sim[name]).max()
    assert error < SCHEMES[name], f"{name}: {error:.3g}"
