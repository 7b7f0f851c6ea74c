"""Scenario files: defaults, overrides, and a clear one-line error for each kind of bad input."""

import subprocess
import sys
import time

import jax.numpy as jnp
import pytest

from jaxquad.config import scenario, schema

BAD_INPUTS = [
    # (override, key named in the message, words of what is accepted)
    ("vehicle.mass=0", "vehicle.mass", "> 0"),
    ("vehicle.mass=-3.5", "vehicle.mass", "> 0"),
    ("vehicle.inertia=[2.0, 0.0, 3.5]", "vehicle.inertia", "> 0"),
    ("vehicle.inertia=[2.0, -1.0, 3.5]", "vehicle.inertia", "> 0"),
    ("vehicle.gravity=nan", "vehicle.gravity", "finite"),
    ("controller.attitude.mu1=inf", "controller.attitude.mu1", "finite"),
    ("initial.velocity=[1.0, nan, 0.0]", "initial.velocity", "finite"),
    ("vehicle.colour='red'", "vehicle.colour", "accepted keys"),
    ("controller.attitude.gamma=3", "controller.attitude.gamma", "accepted keys"),
    ("reference.kind='zigzag'", "reference.kind", "one of"),
    ("truth.mass.kind='wobble'", "truth.mass.kind", "one of"),
    ("controller.kind='pid9000'", "controller.kind", "one of"),
    ("controller.attitude.switching='sgn'", "controller.attitude.switching", "one of"),
    ("integration.dt=0", "integration.dt", "> 0"),
    ("integration.dt=-0.001", "integration.dt", "> 0"),
    ("integration.dt=0.0007", "integration.dt", "divide"),
    ("initial.quaternion=[0.0, 0.0, 0.0, 0.0]", "initial.quaternion", "non-zero norm"),
    ("truth.mass.amplitude=2.0", "truth.mass.amplitude", "<= 1"),
    ("controller.attitude.c1=6", "controller.attitude.c1", "c1 < c2"),
    ("metrics.window=500", "metrics.window", "<= integration.duration"),
    ("truth.temperature=3", "truth.temperature", "accepted keys"),
    ("disturbance.wind=3", "disturbance.wind", "accepted keys"),
    ("disturbance.force.kind='hurricane'", "disturbance.force.kind", "one of"),
    ("sensors.position_sigma=-0.1", "sensors.position_sigma", ">= 0"),
    # Monte Carlo settings and distributions
    ("montecarlo.samples=0", "montecarlo.samples", "an integer >= 1"),
    ("montecarlo.chunk_size=-4", "montecarlo.chunk_size", "an integer >= 1"),
    ("montecarlo.rank_by='pos'", "montecarlo.rank_by", "one of 'pos_rms'"),
    (
        "montecarlo.truth.mass.amplitude={ kind = 'beta', low = 0.1, high = 0.3 }",
        "montecarlo.truth.mass.amplitude.kind",
        "one of 'fixed', 'uniform', 'normal', 'choice'",
    ),
    (
        "montecarlo.truth.mass.amplitude={ kind = 'uniform', low = 0.3, high = 0.1 }",
        "montecarlo.truth.mass.amplitude.high",
        ">= montecarlo.truth.mass.amplitude.low = 0.3",
    ),
    (
        "montecarlo.truth.inertia.phase={ kind = 'normal', mean = 0.0, std = 1.0, low = [0.0, 1.0, 2.0], high = 1.0 }",
        "montecarlo.truth.inertia.phase.high",
        "> montecarlo.truth.inertia.phase.low",
    ),
    (
        "montecarlo.truth.mass.amplitude={ kind = 'uniform', low = 0.1, high = 2.0 }",
        "montecarlo.truth.mass.amplitude.high",
        "<= 1",
    ),
    (
        "montecarlo.truth.mass.frequency={ kind = 'uniform', low = 0.1 }",
        "montecarlo.truth.mass.frequency.high",
        "required with kind = 'uniform'",
    ),
    (
        "montecarlo.initial.position={ kind = 'normal', mean = 0.0, std = 0.0 }",
        "montecarlo.initial.position.std",
        "> 0",
    ),
    (
        "montecarlo.controller.attitude.mu1={ kind = 'choice', values = [2.0, 10.0], weights = [1.0] }",
        "montecarlo.controller.attitude.mu1.weights",
        "one per value",
    ),
    (
        "montecarlo.controller.attitude.mu1={ kind = 'choice', values = [] }",
        "montecarlo.controller.attitude.mu1.values",
        "a non-empty list",
    ),
    (
        "montecarlo.controller.attitude.mu1={ kind = 'choice', values = [-2.0, 10.0] }",
        "montecarlo.controller.attitude.mu1.values",
        "> 0",
    ),
    (
        "montecarlo.truth.mass.amplitud={ kind = 'uniform', low = 0.1, high = 0.3 }",
        "montecarlo.truth.mass.amplitud",
        "accepted keys here: amplitude, frequency",
    ),
]


def test_vector_errors_show_the_value_given():
    with pytest.raises(scenario.ScenarioError, match=r"^initial.omega = -inf: expected a finite number or 3 of them$"):
        scenario.load(overrides=["initial.omega=-inf"])


@pytest.mark.parametrize("override, key, accepted", BAD_INPUTS)
def test_bad_input_names_key_value_and_accepted(override, key, accepted):
    with pytest.raises(scenario.ScenarioError) as info:
        scenario.load(overrides=[override])
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(key + " = ")
    assert accepted in message


def test_unknown_section_key_in_file(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[integration]\ndt = 0.001\nstep_size = 3\n")
    with pytest.raises(scenario.ScenarioError, match=r"^integration.step_size = 3: unknown key"):
        scenario.load(path)


def test_changing_a_kind_drops_the_old_kinds_keys():
    loaded = scenario.load(overrides=["truth.mass.kind='step'", "truth.mass.time=5.0", "truth.mass.size=0.3"])
    assert loaded.truth.mass.document() == {"kind": "step", "time": 5.0, "size": 0.3}
    setup = scenario.build(loaded, jnp.float64)
    assert float(setup.plant.truth.mass.step_size) == 0.3


def test_default_scenario_builds_the_paper_setup(paper_setup):
    gains = paper_setup.gains
    assert paper_setup.config.n_steps == 100_000
    assert float(gains.attitude.power) == pytest.approx(0.6)
    assert float(paper_setup.plant.vehicle.mass) == 3.5
    # Initial position error of 5.6 m to the reference.
    p_err = paper_setup.x0.pos.stack() - jnp.asarray([0.0, 0.0, -3.0])
    assert float(jnp.linalg.norm(p_err)) == pytest.approx(5.59, abs=0.01)


def test_every_reference_kind_builds():
    for kind in schema.KINDED["reference"]:
        setup = scenario.build(scenario.load(overrides=[f"reference.kind='{kind}'"]), jnp.float64)
        assert setup.reference.center.stack().shape == (3,)


def test_cli_rejects_bad_input_before_compiling(tmp_path):
    tic = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "jaxquad.app.cli", "simulate", "--set", "vehicle.mass=-1", "--out", str(tmp_path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert lines == ["jaxquad simulate: error: vehicle.mass = -1: expected a finite number > 0"]
    assert "compiling" not in proc.stderr
    assert not (tmp_path / "summary.json").exists()
    assert time.perf_counter() - tic < 60
