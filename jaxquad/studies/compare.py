"""Controllers side by side: the same scenarios, the same uncertainty samples, one table.

For every row (a scenario flown by one control law, with its default or tuned gains), ``compare`` flies

* the row's own run (its Setup), logged every ``log_every`` steps for the figures, and
* a Monte Carlo study of ``samples`` samples of the row's dispersions with its seed. Sample i has
  the same truth, initial state and disturbances under every law (a draw depends only on the seed,
  the sample index and the parameter's name), so rows of one scenario differ by the controller alone.

Each row's record holds the sample means over the non-diverged samples (``ROW_MEANS``, position
RMS over the final window and over the run, attitude RMS and maximum, thrust and torque RMS, peak
body rate, saturation fraction), the 95th percentile of the final-window position RMS, the number
diverged, and the own run's outcome (diverged at which time, or its final-window position RMS).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from jaxquad.sim import metrics as metrics_lib
from jaxquad.sim.rollout import Simulator
from jaxquad.sim.setup import Setup
from jaxquad.studies import montecarlo, statistics

__all__ = ["ROW_MEANS", "Comparison", "Row", "compare", "own_run", "row_metrics"]

ROW_MEANS = (
    "pos_rms_window",
    "pos_rms",
    "att_rms_window_deg",
    "att_max_deg",
    "thrust_rms",
    "rate_peak",
    "saturation_fraction",
    "torque_rms",
)


class Row(NamedTuple):
    """One row of a comparison.

    Attributes:
        scenario: the scenario's name or file (a label).
        controller: the control law's name (a label).
        gains: ``"default"`` or ``"tuned"``.
        setup: the row's closed loop (Setup).
        dispersions: tuple of ``sampling.Dispersion``.
        seed: the study's PRNG seed (the same for every row of a scenario).
        chunk_size: samples per compiled batch.
        record_every: interval of the studies' error series [s].
        rank_by: the metric that ranks the worst samples of the study's summary.
        worst: number of worst samples in the study's summary.
    """

    scenario: str
    controller: str
    gains: str
    setup: Setup
    dispersions: tuple
    seed: int
    chunk_size: int
    record_every: float
    rank_by: str
    worst: int

    @property
    def label(self) -> str:
        """``controller``, with `` (tuned)`` for tuned gains."""
        return self.controller + (" (tuned)" if self.gains == "tuned" else "")


class Comparison(NamedTuple):
    """Result of ``compare``: ``rows`` (one record dict per row, module docstring), ``studies`` (the
    rows' ``montecarlo.Study``) and ``trajectories`` ``{scenario: {label: {name: array}}}`` of the own runs."""

    rows: list
    studies: list
    trajectories: dict


def own_run(setup: Setup, log_every: int) -> tuple:
    """The run of ``setup`` logged every ``log_every`` steps: ``(trajectory, metrics)`` as dicts of NumPy arrays."""
    config = dataclasses.replace(setup.config, log_every=log_every)
    result = Simulator(setup.controller, config).run(setup.gains, setup.plant, setup.reference, setup.x0)
    return metrics_lib.named_arrays(result.trajectory), metrics_lib.named_arrays(result.metrics)


def row_metrics(columns: dict) -> dict:
    """A row's study numbers: ``statistics.nondiverged_means`` of ``ROW_MEANS``, the samples and the
    95th percentile of the final-window position RMS over the non-diverged samples."""
    means = statistics.nondiverged_means(statistics.batched_metrics(columns), ROW_MEANS)
    ok = ~np.asarray(columns["diverged"], bool)
    p95 = float(np.percentile(columns["pos_rms_window"][ok], 95)) if ok.any() else float("nan")
    return {"samples": int(ok.size), **means, "pos_rms_window_p95": p95}


def compare(
    rows: tuple,
    samples: int,
    *,
    log_every: int = 10,
    stores: tuple | None = None,
    progress: Callable[[int, int, Row], None] | None = None,
) -> Comparison:
    """Fly every row (module docstring).

    Args:
        rows: tuple of Row, in table order.
        samples: Monte Carlo samples per row.
        log_every: steps between two logged points of the own runs.
        stores: the chunk store of each row's study (``montecarlo.ChunkStore`` or None), or None for none.
        progress: ``progress(i, n, row)`` is called before row i of n.
    """
    records: list[dict] = []
    studies: list = []
    trajectories: dict = {}
    for i, row in enumerate(rows):
        if progress is not None:
            progress(i, len(rows), row)
        trajectory, metrics = own_run(row.setup, log_every)
        trajectories.setdefault(row.scenario, {})[row.label] = trajectory
        study = montecarlo.montecarlo(
            row.setup,
            row.dispersions,
            samples,
            row.seed,
            chunk_size=row.chunk_size,
            record_every=row.record_every,
            rank_by=row.rank_by,
            worst=row.worst,
            store=None if stores is None else stores[i],
        )
        studies.append(study)
        records.append(
            {
                "scenario": row.scenario,
                "controller": row.controller,
                "gains": row.gains,
                **row_metrics(study.columns),
                "own_diverged": bool(metrics["diverged"]),
                "own_diverge_time": float(metrics["diverge_time"]),
                "own_pos_rms_window": float(metrics["pos_rms_window"]),
                "own_att_max_deg": float(metrics["att_max_deg"]),
            }
        )
    return Comparison(records, studies, trajectories)
