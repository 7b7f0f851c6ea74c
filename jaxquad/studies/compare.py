"""Controllers side by side: the same scenarios, the same uncertainty samples, one table.

For every scenario (a library name such as ``paper`` or ``loop``, or a scenario file) and every
control law (``controller.kind``), ``compare`` flies

* the scenario's own run, logged for the figures, and
* a Monte Carlo study of ``samples`` samples of the scenario's ``[montecarlo]`` distributions with
  its seed. Sample i has the same truth, initial state and disturbances under every law (a draw
  depends only on the seed, the sample index and the parameter's name), so the rows differ by the
  controller alone.

A law named in ``gains`` (``{kind: path of a gains file}``, e.g. ``jaxquad tune``'s gains.toml)
gets a second row with those gains: tuned against tuned.

Files in ``out_dir``:

* ``comparison.md`` and ``comparison.json``: one row per (scenario, law, gains) with the sample
  means over the non-diverged samples (position RMS over the final window and over the run, its
  95th percentile, attitude RMS, thrust and torque RMS, saturation fraction), the number diverged,
  and the scenario's own run's outcome (diverged at which time, or its final-window position RMS);
* ``studies/<scenario>/<row>/``: the Monte Carlo studies (a rerun resumes them);
* ``errors_<scenario>.png``: the own run's position and attitude errors of every row;
* ``fig7_<scenario>.png`` where both ``euler_fts`` and ``qabc_qasmc`` are compared: the paper's
  Fig. 7, position errors and Euler-angle attitude errors of the Euler design against the
  quaternion design.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from jaxquad.app import io, plotting
from jaxquad.config import laws
from jaxquad.config import scenario as scenario_lib
from jaxquad.studies import montecarlo

__all__ = ["DEFAULTS", "CompareError", "Comparison", "compare", "markdown_table", "settings"]

DEFAULTS = {
    "controllers": list(laws.LAWS),
    "scenarios": ["paper", "inverted", "pitched_over", "loop", "figure8_fast"],
    "samples": 256,
    "gains": {},
    "log_every": 10,
    "dir": "runs/compare",
}


class CompareError(ValueError):
    """A comparison setting that is not accepted; the message is one line naming it."""


class Comparison(NamedTuple):
    """Result of ``compare``: ``rows`` (one dict per table row) and ``trajectories``
    ``{scenario: {label: {name: array}}}`` of the scenarios' own runs."""

    rows: list
    trajectories: dict


def settings(given: dict | None = None) -> dict:
    """The comparison settings: ``DEFAULTS`` overlaid with ``given`` (a ``[compare]`` table),
    checked (CompareError or ScenarioError naming the key, before anything is compiled)."""
    out = {**copy.deepcopy(DEFAULTS), **(given or {})}
    unknown = sorted(set(out) - set(DEFAULTS))
    if unknown:
        raise CompareError(
            f"compare.{unknown[0]} = {out[unknown[0]]!r}: unknown key; accepted keys: {', '.join(DEFAULTS)}"
        )
    kinds = out["controllers"]
    if not isinstance(kinds, list) or not kinds or any(k not in laws.LAWS for k in kinds):
        raise CompareError(
            f"compare.controllers = {kinds!r}: expected a non-empty list of {', '.join(repr(k) for k in laws.LAWS)}"
        )
    names = out["scenarios"]
    if not isinstance(names, list) or not names or not all(isinstance(n, str) for n in names):
        raise CompareError(
            f"compare.scenarios = {names!r}: expected a non-empty list of library names "
            f"({', '.join(scenario_lib.builtin_names())}) or scenario files"
        )
    for key in ("samples", "log_every"):
        if isinstance(out[key], bool) or not isinstance(out[key], int) or out[key] < 1:
            raise CompareError(f"compare.{key} = {out[key]!r}: expected an integer >= 1")
    if not isinstance(out["gains"], dict) or any(k not in kinds for k in out["gains"]):
        raise CompareError(
            f'compare.gains = {out["gains"]!r}: expected a table {{kind = "gains.toml"}} whose '
            f"kinds are among compare.controllers = {kinds!r}"
        )
    if not isinstance(out["dir"], str):
        raise CompareError(f"compare.dir = {out['dir']!r}: expected a string")
    for row in _rows(out):
        _document(row, out)  # every scenario file, gains file and override must load
    return out


def _rows(config: dict) -> list:
    """``{"scenario", "controller", "gains"}`` of every table row, in table order."""
    rows = []
    for name in config["scenarios"]:
        for kind in config["controllers"]:
            rows.append({"scenario": name, "controller": kind, "gains": "default"})
            if kind in config["gains"]:
                rows.append({"scenario": name, "controller": kind, "gains": "tuned"})
    return rows


def _label(row: dict) -> str:
    return row["controller"] + (" (tuned)" if row["gains"] == "tuned" else "")


def _document(row: dict, config: dict) -> dict:
    """The validated scenario of one row."""
    gains = config["gains"][row["controller"]] if row["gains"] == "tuned" else None
    return scenario_lib.load([row["scenario"]], [f"controller.kind='{row['controller']}'"], gains=gains)


def _own_run(doc: dict, dtype, log_every: int) -> tuple:
    """The scenario's own run, logged every ``log_every`` steps: (trajectory, metrics) as NumPy arrays."""
    doc = copy.deepcopy(doc)
    doc.setdefault("output", {}).update({"trajectory": True, "log_every": log_every})
    scenario_lib.validate(doc)
    return scenario_lib.own_run(doc, dtype)


def _row_metrics(columns: dict) -> dict:
    """Means over the non-diverged samples of a study's columns, the 95th percentile of the
    final-window position RMS and the number diverged."""
    ok = ~np.asarray(columns["diverged"], bool)
    mean = lambda v: float(np.mean(v[ok])) if ok.any() else float("nan")
    out = {"samples": int(ok.size), "diverged": int(np.sum(~ok))}
    for name in (
        "pos_rms_window",
        "pos_rms",
        "att_rms_window_deg",
        "att_max_deg",
        "thrust_rms",
        "rate_peak",
        "saturation_fraction",
    ):
        out[name] = mean(np.asarray(columns[name]))
    out["pos_rms_window_p95"] = float(np.percentile(columns["pos_rms_window"][ok], 95)) if ok.any() else float("nan")
    out["torque_rms"] = mean(np.linalg.norm(np.asarray(columns["torque_rms"]), axis=-1))
    return out


def compare(config: dict, out_dir=None, dtype=jnp.float32, progress: Callable | None = None) -> Comparison:
    """Fly every row of ``config`` (``settings``) and write the files of the module docstring.

    ``progress(i, n, row)`` is called before row i of n.
    """
    config = settings(config)
    out_dir = Path(out_dir or config["dir"])
    rows, trajectories = [], {}
    plan = _rows(config)
    for i, row in enumerate(plan):
        if progress is not None:
            progress(i, len(plan), row)
        doc = _document(row, config)
        label = _label(row)
        trajectory, metrics = _own_run(doc, dtype, config["log_every"])
        trajectories.setdefault(row["scenario"], {})[label] = trajectory
        study_dir = out_dir / "studies" / Path(row["scenario"]).stem / label.replace(" (tuned)", "_tuned")
        study = montecarlo.montecarlo(doc, n_samples=config["samples"], out_dir=study_dir, dtype=dtype, figures=False)
        rows.append(
            {
                **row,
                **_row_metrics(study.columns),
                "own_diverged": bool(metrics["diverged"]),
                "own_diverge_time": float(metrics["diverge_time"]),
                "own_pos_rms_window": float(metrics["pos_rms_window"]),
                "own_att_max_deg": float(metrics["att_max_deg"]),
            }
        )
    io.write_json(out_dir / "comparison.json", {"dtype": jnp.dtype(dtype).name, "settings": config, "rows": rows})
    with io.atomic_path(out_dir / "comparison.md") as tmp:
        tmp.write_text(markdown_table(rows) + "\n")
    for name, runs in trajectories.items():
        stem = Path(name).stem
        plotting.save_figure(
            plotting.comparison_errors_figure(runs, title=f"{stem}: own run"), out_dir / f"errors_{stem}.png"
        )
        if {"euler_fts", "qabc_qasmc"} <= set(runs):
            plotting.save_figure(
                plotting.euler_quaternion_figure(
                    runs["euler_fts"], runs["qabc_qasmc"], title=f"{stem}: Euler-angle design against quaternion design"
                ),
                out_dir / f"fig7_{stem}.png",
            )
    return Comparison(rows, trajectories)


def _cell(value, digits=4) -> str:
    return "-" if value is None or (isinstance(value, float) and np.isnan(value)) else f"{value:.{digits}g}"


def markdown_table(rows: list) -> str:
    """The comparison table in Markdown (module docstring)."""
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
