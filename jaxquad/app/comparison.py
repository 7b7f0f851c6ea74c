"""A comparison of control laws on disk: what ``jaxquad compare`` runs (``jaxquad.studies.compare``).

``run(config, dtype)`` flies the rows of checked ``[compare]`` settings (``config.compare_plan``) and
writes, in ``config.dir``:

* ``comparison.md`` and ``comparison.json``: one row per (scenario, law, gains) (``markdown_table``);
* ``studies/<scenario>/<row>/``: the rows' Monte Carlo studies (``jaxquad.app.study_dir``; a rerun resumes them);
* ``errors_<scenario>.png``: the own run's position and attitude errors of every row;
* ``fig7_<scenario>.png`` where both ``euler_fts`` and ``qabc_qasmc`` are compared: the paper's
  Fig. 7, position errors and Euler-angle attitude errors of the Euler design against the
  quaternion design.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import jax.numpy as jnp
import numpy as np

from jaxquad.app import io, plotting, study_dir
from jaxquad.config import compare_plan as compare_config
from jaxquad.config import study_plan as study_config
from jaxquad.config.study_plan import StudyPlan
from jaxquad.studies import compare as compare_lib

__all__ = ["markdown_table", "run"]


def _cell(value, digits=4) -> str:
    return "-" if value is None or (isinstance(value, float) and np.isnan(value)) else f"{value:.{digits}g}"


def markdown_table(rows: list) -> str:
    """The comparison table in Markdown: one line per row record (``studies.compare``)."""
    header = (
        "| scenario | controller | gains | diverged | own run | pos RMS final [m] | p95 | pos RMS run [m] | "
        "att RMS final [deg] | att max [deg] | thrust RMS [N] | torque RMS [N m] | saturated |"
    )
    lines = [header, "|" + "---|" * (header.count("|") - 1)]
    for r in rows:
        own = f"diverged at {r['own_diverge_time']:.2f} s" if r["own_diverged"] else f"{r['own_pos_rms_window']:.3g} m"
        lines.append(
            f"| {Path(r['scenario']).stem} | {r['controller']} | {r['gains']} | {r['diverged']}/{r['samples']} "
            f"| {own} | {_cell(r['pos_rms_window'])} | {_cell(r['pos_rms_window_p95'])} | {_cell(r['pos_rms'])} "
            f"| {_cell(r['att_rms_window_deg'])} | {_cell(r['att_max_deg'])} | {_cell(r['thrust_rms'])} "
            f"| {_cell(r['torque_rms'])} | {_cell(r['saturation_fraction'], 2)} |"
        )
    return "\n".join(lines)


def _row(entry: compare_config.RowScenario, plan: StudyPlan, out_dir: Path) -> tuple:
    """``(Row, store)`` of one table row: its typed row (of its study's plan) and study directory."""
    mc = plan.scenario.montecarlo
    row = compare_lib.Row(
        entry.scenario,
        entry.controller,
        entry.gains,
        plan.setup,
        plan.dispersions,
        mc.seed,
        mc.chunk_size,
        mc.record_every,
        mc.rank_by,
        mc.worst,
    )
    directory = out_dir / "studies" / Path(row.scenario).stem / row.label.replace(" (tuned)", "_tuned")
    return row, study_dir.open_store(directory, plan)


def _figures(trajectories: dict, out_dir: Path) -> None:
    for name, runs in trajectories.items():
        stem = Path(name).stem
        plotting.save_figure(plotting.comparison_errors_figure(runs, title=stem), out_dir / f"errors_{stem}.png")
        if {"euler_fts", "qabc_qasmc"} <= set(runs):
            plotting.save_figure(
                plotting.euler_quaternion_figure(runs["euler_fts"], runs["qabc_qasmc"], title=stem),
                out_dir / f"fig7_{stem}.png",
            )


def run(
    config: compare_config.CompareSettings,
    dtype=jnp.float32,
    progress: Callable | None = None,
    samples_as: str = "compare.samples",
) -> compare_lib.Comparison:
    """Fly every row of checked settings ``config`` (``config.compare_plan.settings``) and write the files
    of the module docstring; ``progress(i, n, row)`` is called before row i of n. Every row's study is
    resolved before anything is written: a study whose results would not fit in memory is a
    TooLargeError (``app.memory``) naming ``samples_as`` (how the user gave the sample count)."""
    out_dir = Path(config.dir)
    entries = config.rows
    plans = [
        study_dir.fits(study_config.plan(e.run, dtype), (samples_as, f"integration.duration (of {e.scenario!r})"))
        for e in entries
    ]
    rows, stores = zip(*(_row(e, plan, out_dir) for e, plan in zip(entries, plans)))
    result = compare_lib.compare(rows, config.samples, log_every=config.log_every, stores=stores, progress=progress)
    for study, plan, store in zip(result.studies, plans, stores):
        study_dir.finish(study, plan.scenario.name, store, figures=False)
    io.write_json(
        out_dir / "comparison.json", {"dtype": jnp.dtype(dtype).name, "settings": config.table(), "rows": result.rows}
    )
    with io.atomic_path(out_dir / "comparison.md") as tmp:
        tmp.write_text(markdown_table(result.rows) + "\n")
    _figures(result.trajectories, out_dir)
    return result
