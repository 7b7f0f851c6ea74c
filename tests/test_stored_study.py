"""A batched float64 Monte Carlo study gives, column by column, the values stored from an earlier
verified run bit for bit (``data/stored_study_float64.json``: 16 samples of 2 s of the default
scenario's dispersions, every column and error series; float.hex values), under this process's
settings (``conftest``: ``sim.xla_flags``, float64, strict promotion).

The single runs are pinned by ``test_stored_metrics``; this pins what batching adds (the draw, the
axes tree, the block map, the chunk's columns), where a change of the program moves the last bits
while every tolerance-based comparison still passes."""

import json
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from jaxquad.app import study_dir
from jaxquad.config import scenario

STORED = json.loads((Path(__file__).parent / "data" / "stored_study_float64.json").read_text())
NEWER = ("rotor_ratio_peak", "rotor_ratio_pmean")  # metrics that the stored run predates


def test_a_batched_study_equals_the_stored_columns_bitwise():
    study = study_dir.run(scenario.load(overrides=STORED["overrides"]), None, jnp.float64, figures=False)
    assert set(study.columns) - set(STORED["columns"]) == set(NEWER)
    assert set(STORED["columns"]) <= set(study.columns)
    for name, hexes in STORED["columns"].items():
        got = np.ravel(np.asarray(study.columns[name], np.float64))
        expected = np.asarray([float.fromhex(h) for h in hexes])
        np.testing.assert_array_equal(got, expected, err_msg=name)
