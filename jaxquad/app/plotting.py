"""Figures of one rollout, with the information of the paper's Fig. 4, and of a Monte Carlo study.

The rollout figures take a trajectory as a dict of NumPy arrays (the names of
``rollout.Trajectory``); ``save_simulation_figures`` writes them all as PNG files. The study figures
take the columns of ``montecarlo.Study`` (dict of (N, ...) arrays); ``save_study_figures`` writes
them. Every function returns a matplotlib Figure.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from jaxquad.app.io import atomic_path
from jaxquad.math import euler, quaternion

__all__ = [
    "adaptation_figure",
    "comparison_errors_figure",
    "ecdf_figure",
    "envelope_figure",
    "error_figure",
    "euler_errors",
    "euler_quaternion_figure",
    "input_figure",
    "save_figure",
    "save_simulation_figures",
    "save_study_figures",
    "tracking_figure",
]

AXES = ("x (north)", "y (east)", "z (down)")


def _subplots(nrows=1, ncols=1, figsize=None, **grid):
    """A figure (``matplotlib.figure.Figure``: no pyplot, no backend, no global state) with an
    ``nrows`` x ``ncols`` grid of axes (``Figure.subplots`` options in ``grid``), constrained layout."""
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.subplots(nrows, ncols, **grid)


def tracking_figure(traj: dict, title: str = ""):
    """3-D path against the reference, and each inertial axis against time."""
    fig = Figure(figsize=(12, 6.5), layout="constrained")
    grid = fig.add_gridspec(3, 2, width_ratios=(1.2, 1))
    ax3d = fig.add_subplot(grid[:, 0], projection="3d")
    pos, ref = traj["pos"], traj["pos_des"]
    ax3d.plot(ref[:, 0], ref[:, 1], -ref[:, 2], "k--", lw=1.2, label="reference p_d")
    ax3d.plot(pos[:, 0], pos[:, 1], -pos[:, 2], "C0", lw=1.2, label="vehicle p")
    ax3d.scatter(*pos[0, :2], -pos[0, 2], color="C3", label="start")
    ax3d.set_xlabel("x north [m]")
    ax3d.set_ylabel("y east [m]")
    ax3d.set_zlabel("altitude -z [m]")
    ax3d.legend(loc="upper left")
    for i in range(3):
        ax = fig.add_subplot(grid[i, 1])
        ax.plot(traj["t"], ref[:, i], "k--", lw=1.2, label="p_d")
        ax.plot(traj["t"], pos[:, i], "C0", lw=1.2, label="p")
        ax.set_ylabel(f"{AXES[i]} [m]")
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(loc="upper right")
    ax.set_xlabel("t [s]")
    fig.suptitle(f"Position tracking {title}".strip())
    return fig


def error_figure(traj: dict, title: str = ""):
    """Position error per axis (linear), its norm and the attitude error angle (log scales)."""
    fig, axes = _subplots(3, 1, figsize=(10, 8), sharex=True)
    t, err = traj["t"], traj["pos"] - traj["pos_des"]
    for i in range(3):
        axes[0].plot(t, err[:, i], label=AXES[i])
    axes[0].set_ylabel("p - p_d [m]")
    axes[0].legend(loc="upper right")
    axes[1].semilogy(t, np.linalg.norm(err, axis=1), "C0")
    axes[1].set_ylabel("||p - p_d|| [m]")
    axes[2].semilogy(t, np.degrees(np.maximum(traj["att_err"], 1e-12)), "C1")
    axes[2].set_ylabel("attitude error [deg]")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    fig.suptitle(f"Tracking errors {title}".strip())
    return fig


def input_figure(traj: dict, title: str = ""):
    """Thrust and body torques."""
    fig, axes = _subplots(2, 1, figsize=(10, 6), sharex=True)
    axes[0].plot(traj["t"], traj["thrust"], "C0")
    axes[0].set_ylabel("thrust [N]")
    for i, name in enumerate(("tau_1 (roll)", "tau_2 (pitch)", "tau_3 (yaw)")):
        axes[1].plot(traj["t"], traj["torque"][:, i], label=name, lw=1)
    axes[1].set_ylabel("torque [N m]")
    axes[1].set_xlabel("t [s]")
    axes[1].legend(loc="upper right")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(f"Control inputs {title}".strip())
    return fig


def adaptation_figure(traj: dict, title: str = ""):
    """The controller's adaptive estimates, one panel per ``estimates.*`` entry of ``traj`` (the
    cascade's psi_hat, Lambda_hat and mass_hat, the Euler FTSMC's psi_hat, k_hat and mass_hat, the PID's
    integral)."""
    names = [key for key in traj if key.startswith("estimates.")]
    rows = max(len(names), 1)
    fig, axes = _subplots(rows, 1, figsize=(10, 3 * rows), sharex=True, squeeze=False)
    axes = axes[:, 0]
    for ax, key in zip(axes, names):
        label = key.removeprefix("estimates.")
        values = np.reshape(traj[key], (len(traj["t"]), -1))
        held = " (constant: not adapted)" if np.all(values == values[:1]) else ""  # e.g. m̂ with γm = 0
        for i in range(values.shape[1]):
            ax.plot(traj["t"], values[:, i], label=(f"{label}_{i + 1}" if values.shape[1] > 1 else label) + held)
        ax.set_ylabel(label)
        ax.legend(loc="lower right")
    if not names:
        axes[0].text(0.5, 0.5, "no adaptive estimates", ha="center", va="center", transform=axes[0].transAxes)
    axes[-1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(f"Adaptive estimates {title}".strip())
    return fig


FIGURES = {
    "tracking.png": tracking_figure,
    "errors.png": error_figure,
    "inputs.png": input_figure,
    "adaptation.png": adaptation_figure,
}


def save_figure(fig, path: Path) -> Path:
    """Write ``fig`` as a PNG file at ``path``, atomically."""
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    return path


def save_simulation_figures(traj: dict, out_dir, title: str = "") -> list:
    """Write every rollout figure of this module to ``out_dir``; returns the paths written."""
    return [save_figure(make(traj, title), Path(out_dir) / name) for name, make in FIGURES.items()]


# Monte Carlo study -------------------------------------------------------------------------------

STUDY_SERIES = (("pos_err_series", "||p - p_d|| [m]"), ("att_err_deg_series", "attitude error [deg]"))
ECDF_METRICS = (
    ("pos_rms", "position RMS, whole run [m]"),
    ("pos_rms_window", "position RMS, final window [m]"),
    ("pos_err_max_settled", "max ||p - p_d|| after settling [m]"),
    ("att_rms_window_deg", "attitude RMS, final window [deg]"),
    ("att_max_deg", "max attitude error [deg]"),
    ("thrust_peak", "peak thrust [N]"),
    ("torque_peak", "peak |torque|, largest axis [N m]"),
    ("guard_fraction", "fraction of steps with the guard active"),
)


def envelope_figure(columns: dict, t, highlight=(), title: str = ""):
    """Error envelopes over time: median and 5-95 % band of each series over the non-diverged
    samples (log scale), with the samples at rows ``highlight`` drawn over them."""
    fig, axes = _subplots(2, 1, figsize=(10, 7), sharex=True)
    ok = ~np.asarray(columns["diverged"], bool)
    for ax, (name, label) in zip(axes, STUDY_SERIES):
        values = np.asarray(columns[name])
        if np.any(ok):
            low, median, high = np.percentile(values[ok], [5, 50, 95], axis=0)
            ax.fill_between(t, low, high, color="C0", alpha=0.25, lw=0, label="5-95 %")
            ax.plot(t, median, "C0", lw=1.5, label="median")
        for i, row in enumerate(highlight):
            ax.plot(t, values[row], color=f"C{(i + 1) % 10}", lw=0.9, label=f"sample {columns['index'][row]}")
        ax.set_yscale("log")
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
        if ax.get_legend_handles_labels()[0]:  # nothing is drawn where every sample diverged
            ax.legend(loc="upper right", fontsize="small")
    axes[-1].set_xlabel("t [s]")
    kept = int(np.sum(ok))
    fig.suptitle(f"Error envelopes over {kept} non-diverged samples {title}".strip())
    return fig


def ecdf_figure(columns: dict, title: str = ""):
    """Empirical CDFs of the main metrics over the non-diverged samples (vector metrics: their
    largest component)."""
    fig, axes = _subplots(2, 4, figsize=(14, 6.5))
    ok = ~np.asarray(columns["diverged"], bool)
    for ax, (name, label) in zip(axes.flat, ECDF_METRICS):
        values = np.asarray(columns[name])[ok]
        values = np.sort(values.max(axis=1) if values.ndim > 1 else values)
        ax.step(values, np.arange(1, len(values) + 1) / max(len(values), 1), where="post")
        if len(values) and values[0] > 0 and values[-1] > 10 * values[0]:
            ax.set_xscale("log")
        ax.set_xlabel(label)
        ax.set_ylabel("fraction of samples")
        ax.grid(alpha=0.3, which="both")
    failures = int(np.sum(~ok))
    fig.suptitle(f"Metrics over {int(np.sum(ok))} non-diverged samples ({failures} diverged) {title}".strip())
    return fig


def save_study_figures(columns: dict, t, worst_rows, out_dir, title: str = "") -> list:
    """Write ``envelopes.png``, ``worst.png`` (the envelopes with the rows ``worst_rows``) and
    ``metrics.png`` to ``out_dir``; returns the paths written."""
    out_dir = Path(out_dir)
    return [
        save_figure(envelope_figure(columns, t, (), title), out_dir / "envelopes.png"),
        save_figure(envelope_figure(columns, t, worst_rows, f"and the worst samples {title}"), out_dir / "worst.png"),
        save_figure(ecdf_figure(columns, title), out_dir / "metrics.png"),
    ]


# Gain tuning -------------------------------------------------------------------------------------


def landscape_figure(found, title: str = ""):
    """``tune.diagnose``: the training loss along the first gradient (a studies.tuning.Landscape),
    with the steps where training samples diverge marked, and the per-sample gradients' cosines to it."""
    fig, (scan, spread) = _subplots(1, 2, figsize=(11, 4.2))
    scan.plot(found.steps, found.losses, "C0.-", lw=1.0)
    diverging = found.diverged > 0
    if diverging.any():
        scan.plot(found.steps[diverging], found.losses[diverging], "C3x", label="training samples diverge")
        scan.legend(loc="upper left")
    scan.axvline(0.0, color="0.6", lw=0.8)
    scan.set_xlabel("step along -grad/|grad| [unconstrained units]")
    scan.set_ylabel("training loss")
    scan.set_title(f"line scan (largest step {found.jump_ratio:.3g}x the median)")
    spread.hist(found.cosines, bins=np.linspace(-1.0, 1.0, 41), color="C1")
    spread.set_xlabel("cosine of a sample's gradient to the batch gradient")
    spread.set_ylabel("samples")
    spread.set_title(f"per-sample gradients (halves agree at {found.half_cosine:.3f})")
    for ax in (scan, spread):
        ax.grid(alpha=0.3)
    fig.suptitle(f"Tuning landscape at the starting gains {title}".strip())
    return fig


def loss_figure(history: list, title: str = ""):
    """Training loss per iteration and the validation loss where validated (log scale)."""
    fig, ax = _subplots(figsize=(8, 4.5))
    ax.plot([r["iteration"] for r in history], [r["loss"] for r in history], "C0", lw=1.2, label="training")
    validated = [r for r in history if "validation" in r]
    ax.plot(
        [r["iteration"] for r in validated],
        [r["validation"]["loss"] for r in validated],
        "C1o-",
        lw=1.2,
        label="validation (flown law)",
    )
    ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("objective")
    ax.grid(alpha=0.3, which="both")
    ax.legend()
    fig.suptitle(f"Tuning loss {title}".strip())
    return fig


def gains_figure(history: list, title: str = ""):
    """Every tuned gain (each component of a vector gain) over the iterations, one panel per gain."""
    names = list(history[0]["gains"]) if history else []
    columns = max(1, min(3, len(names)))
    rows = max(1, -(-len(names) // columns))
    fig, axes = _subplots(rows, columns, figsize=(4.2 * columns, 3.0 * rows), squeeze=False)
    iterations = [r["iteration"] for r in history]
    for ax, name in zip(axes.flat, names):
        values = np.asarray([np.atleast_1d(r["gains"][name]) for r in history], dtype=np.float64)
        for component in range(values.shape[1]):
            label = "xyz"[component] if values.shape[1] == 3 else None
            ax.plot(iterations, values[:, component], lw=1.2, label=label)
        ax.set_title(name, fontsize="medium")
        ax.set_xlabel("iteration")
        ax.grid(alpha=0.3)
        if values.shape[1] == 3:
            ax.legend(fontsize="small")
    for ax in list(axes.flat)[len(names) :]:
        ax.set_visible(False)
    fig.suptitle(f"Tuned gains {title}".strip())
    return fig


def before_after_envelopes(studies: dict, title: str = ""):
    """Validation error envelopes (median and 5-95 % band over the non-diverged samples) of each
    labelled study ``{label: (columns, t)}``, overlaid."""
    fig, axes = _subplots(2, 1, figsize=(10, 7), sharex=True)
    for i, (label, (columns, t)) in enumerate(studies.items()):
        ok = ~np.asarray(columns["diverged"], bool)
        for ax, (name, ylabel) in zip(axes, STUDY_SERIES):
            values = np.asarray(columns[name])[ok]
            if len(values):
                low, median, high = np.percentile(values, [5, 50, 95], axis=0)
                ax.fill_between(t, low, high, color=f"C{i}", alpha=0.2, lw=0)
                ax.plot(
                    t,
                    median,
                    f"C{i}",
                    lw=1.4,
                    label=f"{label}: median, 5-95 % ({int(np.sum(ok))} samples, {int(np.sum(~ok))} diverged)",
                )
            ax.set_yscale("log")
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3, which="both")
    axes[0].legend(loc="upper right", fontsize="small")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"Validation error envelopes before and after tuning {title}".strip())
    return fig


def before_after_trajectory(runs: dict, title: str = ""):
    """The scenario's own run with each labelled gain set ``{label: trajectory}``: position error
    norm, attitude error and thrust."""
    fig, axes = _subplots(3, 1, figsize=(10, 8), sharex=True)
    for i, (label, traj) in enumerate(runs.items()):
        t = traj["t"]
        axes[0].semilogy(t, np.linalg.norm(traj["pos"] - traj["pos_des"], axis=-1), f"C{i}", lw=1, label=label)
        axes[1].semilogy(t, np.rad2deg(traj["att_err"]), f"C{i}", lw=1, label=label)
        axes[2].plot(t, traj["thrust"], f"C{i}", lw=1, label=label)
    for ax, ylabel in zip(axes, ("||p - p_d|| [m]", "attitude error [deg]", "thrust [N]")):
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, which="both")
        ax.legend(loc="upper right", fontsize="small")
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"The scenario's run before and after tuning {title}".strip())
    return fig


def save_tuning_figures(history: list, studies: dict, runs: dict, out_dir, title: str = "") -> list:
    """Write ``loss.png``, ``gains.png``, ``envelopes.png`` (``studies``) and ``trajectory.png``
    (``runs``) to ``out_dir``; returns the paths written."""
    out_dir = Path(out_dir)
    return [
        save_figure(loss_figure(history, title), out_dir / "loss.png"),
        save_figure(gains_figure(history, title), out_dir / "gains.png"),
        save_figure(before_after_envelopes(studies, title), out_dir / "envelopes.png"),
        save_figure(before_after_trajectory(runs, title), out_dir / "trajectory.png"),
    ]


def comparison_errors_figure(runs: dict, title: str = ""):
    """Position-error norm and attitude error of several runs ``{label: trajectory}`` (log scales);
    a diverged run's curve ends where it diverged."""
    fig, axes = _subplots(2, 1, figsize=(10, 6.5), sharex=True)
    for i, (label, traj) in enumerate(runs.items()):
        t = traj["t"]
        axes[0].semilogy(t, np.linalg.norm(traj["pos"] - traj["pos_des"], axis=1), f"C{i}", label=label)
        axes[1].semilogy(t, np.degrees(np.maximum(traj["att_err"], 1e-12)), f"C{i}", label=label)
    axes[0].set_ylabel("||p - p_d|| [m]")
    axes[1].set_ylabel("attitude error [deg]")
    axes[1].set_xlabel("t [s]")
    axes[0].legend(loc="upper right")
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    fig.suptitle(f"Controllers compared {title}".strip())
    return fig


def euler_errors(traj: dict) -> np.ndarray:
    """(R, 3) ZYX Euler-angle errors (roll, pitch, yaw) of the attitude against the desired one,
    each wrapped to (−180, 180] [deg]."""

    def angles(q):
        return np.stack(
            [np.asarray(a) for a in euler.from_quaternion(quaternion.Quaternion(*np.asarray(q).T))], axis=-1
        )

    return np.degrees(np.asarray(euler.wrap(angles(traj["quat"]) - angles(traj["quat_des"]))))


def euler_quaternion_figure(euler_run: dict, quaternion_run: dict, title: str = ""):
    """The paper's Fig. 7: position errors per axis and ZYX Euler-angle attitude errors of the
    Euler-angle design (red, solid) against the quaternion design (blue, dashed)."""
    fig, axes = _subplots(3, 2, figsize=(12, 7.5), sharex=True)
    names = ("roll", "pitch", "yaw")
    for traj, style, label in ((euler_run, "r-", "Euler-angle design"), (quaternion_run, "b--", "quaternion design")):
        err, angles = traj["pos"] - traj["pos_des"], euler_errors(traj)
        for i in range(3):
            axes[i, 0].plot(traj["t"], err[:, i], style, lw=1.2, label=label)
            axes[i, 1].plot(traj["t"], angles[:, i], style, lw=1.2, label=label)
            axes[i, 0].set_ylabel(f"{AXES[i]} error [m]")
            axes[i, 1].set_ylabel(f"{names[i]} error [deg]")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    axes[0, 0].legend(loc="upper right")
    fig.suptitle(f"Position and Euler-angle errors {title}".strip())
    return fig
