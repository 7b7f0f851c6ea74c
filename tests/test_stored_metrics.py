"""Every library scenario and every control law give, in float64, the metrics stored from an
earlier verified run bit for bit (``data/stored_metrics_float64.json``: 2 s of each scenario's own
run; float.hex values). A case may add overrides of its own: ``crazyflie+single_rate`` is the
``crazyflie`` preset as it flew before it took its firmware's loop rates (both loops at 500 Hz), with
the values stored then; ``crazyflie`` itself (position 100 Hz, attitude 500 Hz) was stored when it
took them, from the multi-rate loop that ``test_multirate.py`` checks against a written-out loop.

The stored run compiled with XLA's default settings and took the feed-forward by nested jvps, which
stays the oracle (``controller.position.feedforward = 'nested_jvp'``); the bit-for-bit check runs the
same way, in a fresh interpreter without ``sim.xla_flags``. Under those flags (this process, the CLI)
XLA:CPU compiles the time loop as one kernel, which changes the last bits, and the default staged
feed-forward computes the same quantities in another order: both give the stored values to
round-off (``RTOL``).

The file keeps the names of that run: ``s_bar_flip_rate`` is now ``surface_flip_rate``, and the two
logged estimates ``psi_hat_final``, ``Lambda_hat_final`` were the first and second fields of the law's
state (zeros where it has fewer), now ``estimates_final.<field>``; it predates the rotor-speed margin
(``rotor_ratio_peak``, ``rotor_ratio_pmean``)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad.config import scenario
from jaxquad.studies import compare

STORED = json.loads((Path(__file__).parent / "data" / "stored_metrics_float64.json").read_text())
ORACLE = "controller.position.feedforward='nested_jvp'"
STAGED = "controller.position.feedforward='staged'"
RTOL = 1e-10  # over a 2 s closed-loop run (measured: below 1e-14)


def _with_stored_names(metrics: dict) -> dict:
    """``metrics`` (``metrics.named_arrays``) under the names of the stored run (module docstring)."""
    estimates = [metrics.pop(name) for name in list(metrics) if name.startswith("estimates_final.")]
    estimates = [e for e in estimates if np.shape(e) == (3,)]  # the stored run predates m̂ (a scalar)
    estimates += [np.zeros(3)] * (2 - len(estimates))
    metrics["psi_hat_final"], metrics["Lambda_hat_final"] = estimates
    metrics["s_bar_flip_rate"] = metrics.pop("surface_flip_rate")
    for name in ("rotor_ratio_peak", "rotor_ratio_pmean"):  # the stored run predates them
        metrics.pop(name)
    return metrics


def run_case(case: str, feedforward: str) -> dict[str, list[float]]:
    """The metrics of ``case`` (a key of the stored file) in float64, under the stored names."""
    stored = STORED["cases"][case]
    kind = stored["kind"]
    overrides = STORED["overrides"] + stored.get("overrides", []) + [feedforward]
    overrides += [f"controller.kind='{kind}'"] if kind else []
    setup = scenario.build(scenario.load([stored["config"]], overrides), jnp.float64)
    _, metrics = compare.own_run(setup, setup.config.log_every)
    return {
        name: np.ravel(np.asarray(value, np.float64)).tolist() for name, value in _with_stored_names(metrics).items()
    }


@pytest.fixture(scope="module")
def default_compiled():
    """Every case by the oracle, in one fresh interpreter with XLA's default settings (no XLA_FLAGS) that
    compiles every program itself (no compilation cache)."""
    code = (
        "import json, jax; jax.config.update('jax_enable_x64', True)\n"
        "jax.config.update('jax_numpy_dtype_promotion', 'strict')\n"
        "import test_stored_metrics as t\n"
        "print(json.dumps({case: t.run_case(case, t.ORACLE) for case in t.STORED['cases']}))"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("XLA_FLAGS", "JAX_COMPILATION_CACHE_DIR")}
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).parent), env.get("PYTHONPATH", "")])
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.splitlines()[-1])


def _compare(case: str, metrics: dict, rtol: float):
    stored = STORED["cases"][case]["metrics"]
    assert set(metrics) == set(stored)
    for name, hexes in stored.items():
        expected = np.asarray([float.fromhex(h) for h in hexes])
        np.testing.assert_allclose(np.asarray(metrics[name]), expected, rtol=rtol, atol=0.0, err_msg=f"{case}: {name}")


@pytest.mark.parametrize("case", sorted(STORED["cases"]))
def test_metrics_equal_the_stored_values_bitwise(case, default_compiled):
    _compare(case, default_compiled[case], rtol=0.0)


@pytest.mark.parametrize("case", ["paper", "paper+euler_fts"])
@pytest.mark.parametrize("feedforward", [ORACLE, STAGED])
def test_under_the_xla_flags_and_the_staged_feedforward_to_round_off(case, feedforward):
    _compare(case, run_case(case, feedforward), rtol=RTOL)
