"""Every library scenario and every control law give, in float64, the metrics stored from an
earlier verified run bit for bit (``data/stored_metrics_float64.json``: 2 s of each scenario's own
run; float.hex values).

The file keeps the names of that run: ``s_bar_flip_rate`` is now ``surface_flip_rate``, and the two
logged estimates ``psi_hat_final``, ``Lambda_hat_final`` were the first and second fields of the law's
state (zeros where it has fewer), now ``estimates_final.<field>``."""

import json
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest

from jaxquad.config import scenario

STORED = json.loads((Path(__file__).parent / "data" / "stored_metrics_float64.json").read_text())


def _with_stored_names(metrics: dict) -> dict:
    """``metrics`` (``metrics.named_arrays``) under the names of the stored run (module docstring)."""
    estimates = [metrics.pop(name) for name in list(metrics) if name.startswith("estimates_final.")]
    estimates += [np.zeros(3)] * (2 - len(estimates))
    metrics["psi_hat_final"], metrics["Lambda_hat_final"] = estimates
    metrics["s_bar_flip_rate"] = metrics.pop("surface_flip_rate")
    return metrics


@pytest.mark.parametrize("case", sorted(STORED["cases"]))
def test_metrics_equal_the_stored_values_bitwise(case):
    stored = STORED["cases"][case]
    kind = stored["kind"]
    overrides = STORED["overrides"] + ([f"controller.kind='{kind}'"] if kind else [])
    _, metrics = scenario.own_run(scenario.load([stored["config"]], overrides), jnp.float64)
    metrics = _with_stored_names(metrics)
    assert set(metrics) == set(stored["metrics"])
    for name, hexes in stored["metrics"].items():
        expected = np.asarray([float.fromhex(h) for h in hexes])
        got = np.ravel(np.asarray(metrics[name], np.float64))
        np.testing.assert_array_equal(got, expected, err_msg=f"{case}: {name}")
