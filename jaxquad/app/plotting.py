"""Figures of one rollout, with the information of the paper's Fig. 4, of a Monte Carlo study, of a
gain tuning and of a comparison of controllers.

The rollout figures take a trajectory as a dict of NumPy arrays (the names of
``rollout.Trajectory``); ``save_simulation_figures`` writes them all as PNG files. The study figures
take the columns of ``montecarlo.Study`` (dict of (N, ...) arrays); ``save_study_figures`` writes
them. Every function returns a matplotlib Figure.

What every figure keeps (``tests/test_figures.py`` checks it):

* each axis that shows data carries its unit in brackets, ``[-]`` for a pure number; a column of
  panels labels its shared time axis once, under the bottom panel;
* legends stand outside the axes, to the right of the panel they describe or under the figure when
  they describe all its panels, so that no legend covers a curve;
* a magnitude that spans more than a decade is drawn on a log axis whose ticks are labelled at
  least every decade (``_magnitude_scale``);
* a title is ``headline: context``, the context being what the caller passes (the scenario's
  name) and, for a study, its counts, each said once.
"""

from __future__ import annotations

from pathlib import Path
from typing import get_type_hints

import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

from jaxquad.app.io import atomic_path
from jaxquad.config.gain_keys import DECLARED
from jaxquad.controllers import cascade, euler_fts, pid
from jaxquad.math import euler, quaternion

__all__ = [
    "adaptation_figure",
    "comparison_errors_figure",
    "ecdf_figure",
    "envelope_figure",
    "error_figure",
    "estimate_unit",
    "euler_errors",
    "euler_quaternion_figure",
    "gain_key",
    "input_figure",
    "save_figure",
    "save_simulation_figures",
    "save_study_figures",
    "settled_index",
    "tracking_figure",
]

AXES = ("x (north)", "y (east)", "z (down)")
# Each adaptive estimate's symbol (mathtext); its unit is the one its law's state declares.
ESTIMATES = {
    "psi_hat": r"\hat{\psi}",
    "Lambda_hat": r"\hat{\Lambda}",
    "mass_hat": r"\hat{m}",
    "k_hat": r"\hat{k}",
    "integral": r"\xi",
}
_STATES = (cascade.CascadeState, euler_fts.EulerFTSState, pid.PIDState)


def estimate_unit(name: str) -> str:
    """The unit of the adaptive estimate ``name``, as the ``Annotated`` type of its law's state declares it."""
    for state in _STATES:
        hints = get_type_hints(state, include_extras=True)
        if name in hints:
            return hints[name].__metadata__[0]
    raise KeyError(name)


def _subplots(nrows=1, ncols=1, figsize=None, **grid):
    """A figure (``matplotlib.figure.Figure``: no pyplot, no backend, no global state) with an
    ``nrows`` x ``ncols`` grid of axes (``Figure.subplots`` options in ``grid``), constrained layout."""
    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.subplots(nrows, ncols, **grid)


def _legend(ax, **options) -> None:
    """The legend of ``ax`` outside it, to its right and level with its top, where it covers no curve
    (constrained layout makes room for it); none where nothing is labelled."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, **options)


def _title(fig, headline: str, *context: str) -> None:
    """``headline: context, ...`` as the figure's title (the empty parts left out)."""
    parts = ", ".join(part for part in context if part)
    fig.suptitle(f"{headline}: {parts}" if parts else headline)


def _magnitude_scale(ax, values=None, which: str = "y") -> None:
    """Put the ``which`` axis of ``ax`` on a log scale when the positive finite ``values`` it shows (by
    default the y data of its lines) span more than a decade (else it stays linear), labelled every
    decade over more than three decades and at 1, 2 and 5 of each decade below that (as plain
    numbers), so that the labels never leave most of the axis bare."""
    if values is None:
        values = np.concatenate([np.ravel(line.get_ydata()) for line in ax.get_lines()] or [np.zeros(0)])
    values = np.asarray(values, dtype=np.float64)
    positive = values[np.isfinite(values) & (values > 0.0)]
    if positive.size == 0 or positive.max() <= 10.0 * positive.min():
        return
    getattr(ax, f"set_{which}scale")("log")
    axis = getattr(ax, f"{which}axis")
    if np.log10(positive.max() / positive.min()) > 3.0:
        axis.set_major_locator(LogLocator(numticks=12))
    else:
        axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
        axis.set_major_formatter(FuncFormatter(lambda value, _: f"{value:g}"))
        axis.set_minor_formatter(NullFormatter())


def tracking_figure(traj: dict, title: str = ""):
    """3-D path against the reference, and each inertial axis against time; one legend, under the
    figure, for all panels."""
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
    axes = [fig.add_subplot(grid[0, 1])]
    axes += [fig.add_subplot(grid[i, 1], sharex=axes[0]) for i in (1, 2)]
    for i, ax in enumerate(axes):
        ax.plot(traj["t"], ref[:, i], "k--", lw=1.2)
        ax.plot(traj["t"], pos[:, i], "C0", lw=1.2)
        ax.set_ylabel(f"{AXES[i]} [m]")
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    fig.legend(*ax3d.get_legend_handles_labels(), loc="outside lower center", ncols=3)
    _title(fig, "Position tracking", title)
    return fig


def error_figure(traj: dict, title: str = ""):
    """Position error per axis (linear), its norm and the attitude error angle (log scales where
    they span more than a decade)."""
    fig, axes = _subplots(3, 1, figsize=(10, 8), sharex=True)
    t, err = traj["t"], traj["pos"] - traj["pos_des"]
    for i in range(3):
        axes[0].plot(t, err[:, i], label=AXES[i])
    axes[0].set_ylabel("p - p_d [m]")
    _legend(axes[0])
    axes[1].plot(t, np.linalg.norm(err, axis=1), "k", lw=1.0)
    axes[1].set_ylabel("||p - p_d|| [m]")
    axes[2].plot(t, np.degrees(np.maximum(traj["att_err"], 1e-12)), "k", lw=1.0)
    axes[2].set_ylabel("attitude error [deg]")
    axes[2].set_xlabel("t [s]")
    for ax in axes[1:]:
        _magnitude_scale(ax)
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    _title(fig, "Tracking errors", title)
    return fig


TORQUES = ("tau_1 (roll)", "tau_2 (pitch)", "tau_3 (yaw)")


def settled_index(torque) -> int:
    """The first record of ``torque`` (R, 3) [N m] after which every component stays within twice the
    largest |tau_i| of the second half of its finite records: where the transient has ended."""
    magnitude = np.max(np.abs(np.asarray(torque, dtype=np.float64)), axis=1)
    finite = int(np.sum(np.isfinite(magnitude)))  # a diverged run's records end in NaN
    half = finite // 2
    level = np.max(magnitude[half:finite], initial=0.0)
    outside = np.nonzero(~(magnitude[:finite] <= 2.0 * level))[0]
    return min(int(outside[-1]) + 1, half) if outside.size else 0


def input_figure(traj: dict, title: str = ""):
    """Thrust and body torques over the whole run, and the torques again from the end of their
    transient (``settled_index``) on a scale of their own.

    The initial error makes a torque transient (about 110 N m in the default run) a hundred times
    the steady torque, which on one linear axis is a flat line at 0. A second panel after the
    transient keeps both on linear axes, where a control engineer reads amplitudes, the sliding
    mode's chattering and the zero crossings directly; a symmetric-log axis would distort the
    steady oscillation's shape around its linear threshold, and an inset at this size is too small
    to read it."""
    fig = Figure(figsize=(10, 8.5), layout="constrained")
    grid = fig.add_gridspec(3, 1)
    thrust_ax = fig.add_subplot(grid[0])
    torque_ax = fig.add_subplot(grid[1], sharex=thrust_ax)
    steady_ax = fig.add_subplot(grid[2])
    t, torque = traj["t"], traj["torque"]
    start = settled_index(torque)
    thrust_ax.plot(t, traj["thrust"], "C0")
    thrust_ax.set_ylabel("thrust [N]")
    for i, name in enumerate(TORQUES):
        torque_ax.plot(t, torque[:, i], f"C{i}", lw=1, label=name)
        steady_ax.plot(t[start:], torque[start:, i], f"C{i}", lw=1)
    torque_ax.axvline(t[start], color="0.4", ls=":", lw=1.0, label="transient ends")
    torque_ax.set_ylabel("torque [N m]")
    torque_ax.set_xlabel("t [s]")
    _legend(torque_ax)
    steady_ax.set_ylabel("torque [N m]")
    steady_ax.set_xlabel("t [s]")
    steady_ax.set_title(f"after the transient, from t = {t[start]:.3g} s", fontsize="medium")
    for ax in (thrust_ax, torque_ax, steady_ax):
        ax.grid(alpha=0.3)
    _title(fig, "Control inputs", title)
    return fig


def adaptation_figure(traj: dict, title: str = ""):
    """The controller's adaptive estimates, one panel per ``estimates.*`` entry of ``traj`` (the
    cascade's psi_hat, Lambda_hat and mass_hat, the Euler FTSMC's psi_hat, k_hat and mass_hat, the PID's
    integral), each in the unit its law's state declares (``estimate_unit``)."""
    names = [key.removeprefix("estimates.") for key in traj if key.startswith("estimates.")]
    rows = max(len(names), 1)
    fig, axes = _subplots(rows, 1, figsize=(10, 3 * rows), sharex=True, squeeze=False)
    axes = axes[:, 0]
    for ax, name in zip(axes, names):
        symbol, unit = ESTIMATES[name], estimate_unit(name)
        values = np.reshape(traj[f"estimates.{name}"], (len(traj["t"]), -1))
        held = " (constant: not adapted)" if np.all(values == values[:1]) else ""  # e.g. m̂ with γm = 0
        for i in range(values.shape[1]):
            label = f"${symbol}_{i + 1}$" if values.shape[1] > 1 else f"${symbol}$"
            ax.plot(traj["t"], values[:, i], label=label + held)
        ax.set_ylabel(f"${symbol}$ [{unit}]")
        _legend(ax)
    if not names:
        axes[0].text(0.5, 0.5, "no adaptive estimates", ha="center", va="center", transform=axes[0].transAxes)
    axes[-1].set_xlabel("t [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    _title(fig, "Adaptive estimates", title)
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
    ("guard_fraction", "fraction of steps with the guard active [-]"),
)


def _counts(columns: dict) -> str:
    """How many samples a study holds and how many diverged (left out of its statistics)."""
    diverged = np.asarray(columns["diverged"], bool)
    left_out = f"{int(np.sum(diverged))} diverged and left out" if diverged.any() else "none diverged"
    return f"{diverged.size} samples, {left_out}"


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
        _magnitude_scale(ax, np.concatenate([values[ok].ravel(), values[list(highlight)].ravel()]))
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, which="both")
    _legend(axes[0], fontsize="small")  # the same entries in both panels
    axes[-1].set_xlabel("t [s]")
    headline = f"Error envelopes and the {len(highlight)} worst runs" if len(highlight) else "Error envelopes"
    _title(fig, headline, title, _counts(columns))
    return fig


def ecdf_figure(columns: dict, title: str = ""):
    """Empirical CDFs of the main metrics over the non-diverged samples (vector metrics: their
    largest component); a metric without a finite value (a run shorter than its settle time) says so."""
    fig, axes = _subplots(2, 4, figsize=(14, 6.5))
    ok = ~np.asarray(columns["diverged"], bool)
    for ax, (name, label) in zip(axes.flat, ECDF_METRICS):
        values = np.asarray(columns[name], dtype=np.float64)[ok]
        values = values.max(axis=1) if values.ndim > 1 else values
        values = np.sort(values[np.isfinite(values)])
        if len(values):
            ax.step(values, np.arange(1, len(values) + 1) / len(values), where="post")
            _magnitude_scale(ax, values, "x")
        else:
            ax.text(0.5, 0.5, "no finite value", ha="center", va="center", transform=ax.transAxes)
        ax.set_xlabel(label)
        ax.set_ylabel("fraction of samples [-]")
        ax.grid(alpha=0.3, which="both")
    _title(fig, "Empirical CDFs of the metrics", title, _counts(columns))
    return fig


def save_study_figures(columns: dict, t, worst_rows, out_dir, title: str = "") -> list:
    """Write ``envelopes.png``, ``worst.png`` (the envelopes with the rows ``worst_rows``) and
    ``metrics.png`` to ``out_dir``; returns the paths written."""
    out_dir = Path(out_dir)
    return [
        save_figure(envelope_figure(columns, t, (), title), out_dir / "envelopes.png"),
        save_figure(envelope_figure(columns, t, worst_rows, title), out_dir / "worst.png"),
        save_figure(ecdf_figure(columns, title), out_dir / "metrics.png"),
    ]


# Gain tuning -------------------------------------------------------------------------------------


def landscape_figure(found, title: str = ""):
    """``tune.diagnose``: the training loss along the first gradient (a studies.tuning.Landscape),
    with the steps where training samples diverge marked, and the per-sample gradients' cosines to it."""
    fig, (scan, spread) = _subplots(1, 2, figsize=(12, 4.2))
    scan.plot(found.steps, found.losses, "C0.-", lw=1.0)
    diverging = found.diverged > 0
    if diverging.any():
        scan.plot(found.steps[diverging], found.losses[diverging], "C3x", label="training samples diverge")
        _legend(scan, fontsize="small")
    scan.axvline(0.0, color="0.6", lw=0.8)
    scan.set_xlabel("step along -grad/|grad| [unconstrained units]")
    scan.set_ylabel("training loss [-]")
    scan.set_title(f"line scan: largest step {found.jump_ratio:.3g}x the median", fontsize="medium")
    spread.hist(found.cosines, bins=np.linspace(-1.0, 1.0, 41), color="C1")
    spread.set_xlabel("cosine of a sample's gradient to the batch gradient [-]")
    spread.set_ylabel("samples [-]")
    spread.set_title(f"per-sample gradients: halves agree at {found.half_cosine:.3f}", fontsize="medium")
    for ax in (scan, spread):
        ax.grid(alpha=0.3)
    _title(fig, "Tuning landscape at the starting gains", title)
    return fig


def loss_figure(history: list, title: str = "", flights: tuple = ("", "")):
    """Training loss per iteration and, on an axis of its own, the validation loss where validated:
    the two fly different samples, horizons and steps (``tune.train`` against ``tune.validation``
    and ``integration.dt``) and the validation the flown switching law, so their values do not
    compare. ``flights`` says what each flies (``("64 samples of 10 s at dt = 0.01 s", ...)``)."""
    fig, (train, valid) = _subplots(2, 1, figsize=(9, 6.5), sharex=True)
    iterations, losses = [r["iteration"] for r in history], [r["loss"] for r in history]
    train.plot(iterations, losses, "C0", lw=1.2)
    train.set_ylabel("training loss [-]")
    train.set_title(_flown("mean objective of the tune.train samples", flights[0]), fontsize="medium")
    validated = [r for r in history if "validation" in r]
    if validated:
        checks = [r["validation"]["loss"] for r in validated]
        valid.plot([r["iteration"] for r in validated], checks, "C1o-", lw=1.2)
        _magnitude_scale(valid, checks)
    else:
        valid.text(0.5, 0.5, "not validated (tune.validate_every)", ha="center", va="center", transform=valid.transAxes)
    valid.set_ylabel("validation loss [-]")
    valid.set_title(
        _flown("mean objective of the held-out tune.validation samples, flown law", flights[1]), fontsize="medium"
    )
    valid.set_xlabel("iteration [-]")
    _magnitude_scale(train, losses)
    for ax in (train, valid):
        ax.grid(alpha=0.3, which="both")
    _title(fig, "Tuning loss", title)
    return fig


def _flown(what: str, flights: str) -> str:
    """``what: flights``, or ``what`` alone where ``flights`` is not given."""
    return f"{what}: {flights}" if flights else what


def gain_key(name: str) -> tuple:
    """``(key, unit)`` of the tuned gain ``name`` (its path in the gains pytree: ``attitude.lam``): its
    scenario key (``lambda``) and unit, as its law declares them (``config.gain_keys.DECLARED``)."""
    field = name.split(".")[-1]
    gain = next(gain for table in DECLARED.values() for gain in table.gains() if gain.name == field)
    return gain.key, gain.unit


def gains_figure(history: list, title: str = ""):
    """Every tuned gain (each component of a vector gain) over the iterations, one panel per gain, in
    the unit of its scenario key (``gain_key``); one legend of the components under the figure."""
    names = list(history[0]["gains"]) if history else []
    columns = max(1, min(3, len(names)))
    rows = max(1, -(-len(names) // columns))
    fig, axes = _subplots(rows, columns, figsize=(4.2 * columns, 3.0 * rows), squeeze=False)
    iterations = [r["iteration"] for r in history]
    components = []
    for ax, name in zip(axes.flat, names):
        values = np.asarray([np.atleast_1d(r["gains"][name]) for r in history], dtype=np.float64)
        if values.shape[1] == 3:
            components = [
                ax.plot(iterations, values[:, i], f"C{i}", lw=1.2, label=f"{'xyz'[i]} component")[0] for i in range(3)
            ]
        else:
            ax.plot(iterations, values, "k", lw=1.2)
        ax.set_title(name, fontsize="medium")
        key, unit = gain_key(name)
        ax.set_ylabel(f"{key} [{unit}]")
        ax.set_xlabel("iteration [-]")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(names) :]:
        ax.set_visible(False)
    if components:
        fig.legend(handles=components, loc="outside lower center", ncols=3)
    _title(fig, "Tuned gains", title)
    return fig


def before_after_envelopes(studies: dict, title: str = ""):
    """Validation error envelopes (median and 5-95 % band over the non-diverged samples) of each
    labelled study ``{label: (columns, t)}``, overlaid."""
    fig, axes = _subplots(2, 1, figsize=(10, 7), sharex=True)
    for ax, (name, ylabel) in zip(axes, STUDY_SERIES):
        shown: list[np.ndarray] = []
        for i, (label, (columns, t)) in enumerate(studies.items()):
            ok = ~np.asarray(columns["diverged"], bool)
            values = np.asarray(columns[name])[ok]
            if len(values):
                low, median, high = np.percentile(values, [5, 50, 95], axis=0)
                ax.fill_between(t, low, high, color=f"C{i}", alpha=0.2, lw=0)
                ax.plot(t, median, f"C{i}", lw=1.4, label=f"{label}: median, 5-95 %, {_counts(columns)}")
                shown.append(values)
        if shown:
            _magnitude_scale(ax, np.concatenate([v.ravel() for v in shown]))
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, which="both")
    _legend(axes[0], fontsize="small")
    axes[-1].set_xlabel("t [s]")
    _title(fig, "Validation error envelopes before and after tuning", title)
    return fig


def before_after_trajectory(runs: dict, title: str = ""):
    """The scenario's own run with each labelled gain set ``{label: trajectory}``: position error
    norm, attitude error and thrust."""
    fig, axes = _subplots(3, 1, figsize=(10, 8), sharex=True)
    for i, (label, traj) in enumerate(runs.items()):
        t = traj["t"]
        axes[0].plot(t, np.linalg.norm(traj["pos"] - traj["pos_des"], axis=-1), f"C{i}", lw=1, label=label)
        axes[1].plot(t, np.rad2deg(np.maximum(traj["att_err"], 1e-12)), f"C{i}", lw=1)
        axes[2].plot(t, traj["thrust"], f"C{i}", lw=1)
    for ax in axes[:2]:
        _magnitude_scale(ax)
    for ax, ylabel in zip(axes, ("||p - p_d|| [m]", "attitude error [deg]", "thrust [N]")):
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3, which="both")
    _legend(axes[0], fontsize="small")
    axes[-1].set_xlabel("t [s]")
    _title(fig, "The scenario's own run before and after tuning", title)
    return fig


def save_tuning_figures(
    history: list, studies: dict, runs: dict, out_dir, title: str = "", flights: tuple = ("", "")
) -> list:
    """Write ``loss.png`` (what training and validation fly: ``flights``, as ``loss_figure`` takes it),
    ``gains.png``, ``envelopes.png`` (``studies``) and ``trajectory.png`` (``runs``) to ``out_dir``;
    returns the paths written."""
    out_dir = Path(out_dir)
    return [
        save_figure(loss_figure(history, title, flights), out_dir / "loss.png"),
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
        axes[0].plot(t, np.linalg.norm(traj["pos"] - traj["pos_des"], axis=1), f"C{i}", label=label)
        axes[1].plot(t, np.degrees(np.maximum(traj["att_err"], 1e-12)), f"C{i}")
    for ax in axes:
        _magnitude_scale(ax)
    axes[0].set_ylabel("||p - p_d|| [m]")
    axes[1].set_ylabel("attitude error [deg]")
    axes[1].set_xlabel("t [s]")
    _legend(axes[0])
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    _title(fig, "Each controller's own run", title)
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
    Euler-angle design (red, solid) against the quaternion design (blue, dashed); one legend under
    the figure."""
    fig, axes = _subplots(3, 2, figsize=(12, 7.5), sharex=True)
    names = ("roll", "pitch", "yaw")
    for traj, style, label in ((euler_run, "r-", "Euler-angle design"), (quaternion_run, "b--", "quaternion design")):
        err, angles = traj["pos"] - traj["pos_des"], euler_errors(traj)
        for i in range(3):
            axes[i, 0].plot(traj["t"], err[:, i], style, lw=1.2, label=label)
            axes[i, 1].plot(traj["t"], angles[:, i], style, lw=1.2)
            axes[i, 0].set_ylabel(f"{AXES[i]} error [m]")
            axes[i, 1].set_ylabel(f"{names[i]} error [deg]")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    for ax in axes.flat:
        ax.grid(alpha=0.3)
    fig.legend(*axes[0, 0].get_legend_handles_labels(), loc="outside lower center", ncols=2)
    _title(fig, "Position and attitude errors, Euler-angle against quaternion design (Fig. 7)", title)
    return fig
