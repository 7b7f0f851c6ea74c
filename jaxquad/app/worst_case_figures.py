"""Figures of a worst-case search (``app.worst_case_study``), in the style of ``app.plotting``: the knot
signals found against their bounds, the loop's response under them, and the search's best cost
against wall-clock time beside the Monte Carlo streams it is ranked against."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jaxquad.app import plotting
from jaxquad.app.plotting import _legend, _magnitude_scale, _subplots, _title
from jaxquad.sim import metrics as metrics_lib
from jaxquad.studies import worst_case as wc

__all__ = ["response_figure", "save", "search_figure", "signals_figure"]

# Each channel's axis label and the factor from its signal's unit to the one shown.
SHOWN = {
    "mass": ("m/m0 - 1 [%]", 100.0),
    "inertia": ("J_ii/J0_ii - 1 [%]", 100.0),
    "force": ("f_d in {I} [N]", 1.0),
    "torque": ("tau_d in {B} [N m]", 1.0),
}
RESPONSE_ESTIMATES = ("psi_hat", "Lambda_hat", "mass_hat")


def signals_figure(box: wc.Box, times, paths, knots, title: str = ""):
    """Each searched channel's knot signals (``paths`` (C, T) at ``times`` (T,) [s], the knots (C, N)
    as dots at ``wc.knot_times``), one panel per channel, with its bounds ±b as grey lines."""
    fig, axes = _subplots(len(box.channels), 1, figsize=(10, 2.6 * len(box.channels) + 0.8), sharex=True, squeeze=False)
    labels, offset = box.labels(), 0
    for ax, name in zip(axes[:, 0], box.channels):
        ylabel, scale = SHOWN[name]
        rows = range(offset, offset + wc.CHANNELS[name])
        offset += len(rows)
        groups: dict = {}  # the components of each distinct bound: one pair of lines per bound
        for i, (axis, row) in enumerate(zip("xyz", rows)):
            ax.plot(times, scale * paths[row], f"C{i}", lw=1.3, label=labels[row])
            ax.plot(wc.knot_times(box), scale * knots[row], f"C{i}o", ms=3)
            groups.setdefault(box.bound[row], []).append(axis)
        for style, (bound, axes_of) in zip(("--", ":", "-."), groups.items()):
            label = "bound" if len(groups) == 1 else f"bound {', '.join(axes_of)}"
            for sign in (-1.0, 1.0):
                ax.axhline(sign * scale * bound, color="0.35", ls=style, lw=1.0, label=label if sign > 0 else None)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        _legend(ax)
    axes[-1, 0].set_xlabel("t [s]")
    _title(fig, "Worst-case signals (dots: knots; grey: bounds)", title)
    return fig


def response_figure(runs: dict, title: str = ""):
    """The position error norm, the attitude error and the adaptive estimates (``RESPONSE_ESTIMATES``
    the law has) of each run ``{label: trajectory}``: the first solid, the others dashed, a colour per
    component of a vector estimate."""
    first = next(iter(runs.values()))
    names = [name for name in RESPONSE_ESTIMATES if f"estimates.{name}" in first]
    fig, axes = _subplots(2 + len(names), 1, figsize=(10, 2.6 * (2 + len(names)) + 0.8), sharex=True)
    for k, (label, traj) in enumerate(runs.items()):
        t, style = traj["t"], "-" if k == 0 else "--"
        axes[0].plot(t, np.linalg.norm(traj["pos"] - traj["pos_des"], axis=1), f"k{style}", lw=1.1, label=label)
        axes[1].plot(t, np.degrees(np.maximum(traj["att_err"], 1e-12)), f"k{style}", lw=1.1)
        for ax, name in zip(axes[2:], names):
            values = np.reshape(traj[f"estimates.{name}"], (len(t), -1))
            for i in range(values.shape[1]):
                symbol = plotting.ESTIMATES[name] + (f"_{i + 1}" if values.shape[1] > 1 else "")
                held = " (constant: not adapted)" if np.all(values == values[:1]) else ""  # e.g. m̂ with γm = 0
                ax.plot(t, values[:, i], f"C{i}{style}", lw=1.1, label=f"${symbol}${held}" if k == 0 else None)
    axes[0].set_ylabel("||p - p_d|| [m]")
    axes[1].set_ylabel("attitude error [deg]")
    for ax in axes[:2]:
        _magnitude_scale(ax)
    for ax, name in zip(axes[2:], names):
        ax.set_ylabel(f"${plotting.ESTIMATES[name]}$ [{plotting.estimate_unit(name)}]")
        _legend(ax)
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    _legend(axes[0])
    axes[-1].set_xlabel("t [s]")
    _title(fig, "Response, worst case solid and the scenario's own signals dashed", title)
    return fig


def search_figure(summary: dict, title: str = ""):
    """The search's best cost so far against its wall-clock time (compilation included), its float64
    confirmation, and the max of each Monte Carlo stream it is ranked against (dashed)."""
    fig, ax = _subplots(figsize=(9, 4.5))
    curve = np.asarray(summary["curve"], np.float64).reshape(-1, 2)
    ax.step(curve[:, 0], curve[:, 1], "C0", where="post", lw=1.4, marker=".", label=f"{summary['method']}: best so far")
    ax.plot(curve[-1:, 0], [summary["worst_cost_float64"]], "C3*", ms=10, label="float64, own step")
    for i, (kind, rank) in enumerate(summary["rank"].items()):
        if rank["max"] is not None and np.isfinite(rank["max"]):
            ax.axhline(rank["max"], color=f"C{i + 1}", ls="--", lw=1.0, label=f"{kind}: max of {rank['samples']}")
    unit = metrics_lib.units()[summary["objective"]]
    ax.set_xlim(0.0, 1.03 * curve[-1, 0])  # from the search's start: the first point comes after compiling
    ax.set_xlabel("wall clock, compilation included [s]")
    ax.set_ylabel(f"{summary['objective']} [{unit}]")
    ax.grid(alpha=0.3)
    _legend(ax)
    _title(fig, "Worst-case search", title, f"{summary['dims']} dimensions")
    return fig


def save(box: wc.Box, times, paths, runs: dict, summary: dict, out_dir) -> list:
    """Write ``signals.png``, ``response.png`` and ``search.png`` to ``out_dir``; returns the paths."""
    out_dir, title = Path(out_dir), summary["scenario"]
    knots = np.asarray([summary["knots"][label] for label in box.labels()])
    return [
        plotting.save_figure(signals_figure(box, times, paths, knots, title), out_dir / "signals.png"),
        plotting.save_figure(response_figure(runs, title), out_dir / "response.png"),
        plotting.save_figure(search_figure(summary, title), out_dir / "search.png"),
    ]
