"""The figures of ``simulate``, ``montecarlo``, ``tune`` and ``compare`` (``jaxquad.app.plotting``), built
from synthetic data shaped as the real trajectory, study columns, tuning history and landscape: a unit
on every axis that shows data, legends off the data, titles that say each thing once, log axes with
enough tick labels, and the torque after the transient on a scale of its own."""

import re

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PathCollection
from matplotlib.transforms import Bbox

from jaxquad.app import plotting
from jaxquad.config.gain_keys import TUNABLE
from jaxquad.config.sections import SCENARIO_SECTIONS
from jaxquad.controllers import cascade, euler_fts, pid, se3
from jaxquad.controllers.gains import ALIASES
from jaxquad.studies.montecarlo import SERIES
from jaxquad.studies.tuning.diagnostics import Landscape

UNIT = re.compile(r"\[[^\]]+\]")
RECORDS = 501  # records of a synthetic 20 s run
STATES = {
    "qabc_qasmc": cascade.CascadeState,
    "euler_fts": euler_fts.EulerFTSState,
    "pid": pid.PIDState,
    "se3": se3.SE3State,
}


def trajectory(estimates=cascade.CascadeState._fields, duration: float = 20.0) -> dict:
    """A run shaped as ``metrics.named_arrays(Trajectory)``: a figure-eight reference, errors that
    decay from a few metres and ~90 deg, a torque transient of 110 N m that decays to a 0.5 N m
    oscillation, and the estimates named (Vector3s as (R, 3), scalars as (R,))."""
    t = np.linspace(0.0, duration, RECORDS)
    ref = np.stack([3.0 * np.sin(0.3 * t), 1.5 * np.sin(0.6 * t), -3.0 + np.sin(0.1 * t)], axis=1)
    decay = np.exp(-t / 1.5)[:, None]
    err = decay * np.array([-4.0, 3.0, 2.5]) + 0.3 * np.sin(0.5 * t)[:, None] * np.array([0.0, 0.0, 1.0])
    angle = np.radians(90.0) * np.exp(-t / 0.8) + 1e-4
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    quat_des = np.stack([np.cos(0.05 * t), 0 * t, 0 * t, np.sin(0.05 * t)], axis=1)  # yaw 0.1 t
    tilt = np.concatenate([np.cos(angle / 2)[:, None], np.sin(angle / 2)[:, None] * axis], axis=1)
    (w1, v1), (w2, v2) = (quat_des[:, 0], quat_des[:, 1:]), (tilt[:, 0], tilt[:, 1:])  # Q_d ⊗ tilt
    quat = np.concatenate(
        [(w1 * w2 - np.sum(v1 * v2, 1))[:, None], w1[:, None] * v2 + w2[:, None] * v1 + np.cross(v1, v2)], 1
    )
    torque = 110.0 * np.exp(-t / 0.3)[:, None] * np.array([-1.0, 0.7, 0.35]) + 0.5 * np.sin(np.outer(t, [1, 2, 3]))
    traj = {
        "t": t,
        "pos": ref + err,
        "vel": np.gradient(ref + err, t, axis=0),
        "quat": quat,
        "omega": 0.1 * np.ones((RECORDS, 3)),
        "pos_des": ref,
        "quat_des": quat_des,
        "omega_des": np.zeros((RECORDS, 3)),
        "thrust": 34.0 + 55.0 * np.exp(-t / 0.4) + 7.0 * np.sin(0.5 * t),
        "torque": torque,
        "surface": 0.01 * np.ones((RECORDS, 3)),
        "att_err": angle,
        "guard": np.zeros(RECORDS),
        "saturated": np.zeros(RECORDS),
        "rotor_speed": np.zeros((RECORDS, 4)),
    }
    for k, name in enumerate(estimates):
        shape = (RECORDS,) if name == "mass_hat" else (RECORDS, 3)
        grow = (1.0 + k + 0.5 * (1.0 - np.exp(-t / 5.0)))[:, None] * np.array([1.0, 1.2, 1.4])
        traj[f"estimates.{name}"] = np.full(shape, 3.5) if name == "mass_hat" else grow.reshape(shape)
    return traj


def columns(samples: int = 16, diverged: int = 2, records: int = 40) -> tuple:
    """``(columns, t)`` shaped as ``montecarlo.Study``: (N,) and (N, 3) metrics, (N, records) series."""
    rng = np.random.default_rng(0)
    t = np.arange(records) * 0.5
    scale = rng.uniform(0.5, 1.5, samples)[:, None]
    cols = {
        "index": np.arange(samples),
        "diverged": np.arange(samples) < diverged,
        "pos_err_series": scale * (5.0 * np.exp(-t / 2.0) + 0.05 + 0.5 * np.abs(np.sin(0.4 * t))),
        "att_err_deg_series": scale * (95.0 * np.exp(-t / 0.5) + 0.01 + 0.05 * np.abs(np.sin(0.9 * t))),
    }
    for name, _ in plotting.ECDF_METRICS:
        values = rng.uniform(0.1, 3.0, samples if name != "torque_peak" else (samples, 3))
        cols[name] = values if name != "guard_fraction" else np.zeros(samples)
    cols["pos_err_max_settled"] = np.full(samples, np.nan)  # a run shorter than its settle time
    assert set(SERIES) < set(cols)
    return cols, t


PAPER_GAINS = ("position.theta", "position.eta", "position.psi_hat0", "attitude.gamma1", "attitude.mu1", "attitude.lam")


def history(iterations: int = 40, validate_every: int = 20, span: float = 1.3) -> list:
    """A tuning history (``history.json``): the loss falls by ``span`` (a factor), validated every
    ``validate_every`` iterations; the gains named as the records of a paper tuning name them."""
    names = PAPER_GAINS
    records = []
    for i in range(1, iterations + 1):
        loss = 1.5 * span ** (-(i - 1) / (iterations - 1)) * (1.0 + 0.03 * np.sin(i))
        gains = {
            name: ([0.5 + 0.01 * i, 0.6, 0.7 - 0.01 * i] if j % 2 else 10.0 + 0.1 * i) for j, name in enumerate(names)
        }
        record = {"iteration": i, "loss": loss, "best_so_far": loss, "diverged": 0, "gains": gains}
        if i % validate_every == 0:
            record["validation"] = {"loss": 0.72 * span ** (-i / iterations / 4), "diverged": 0}
        records.append(record)
    return records


def landscape() -> Landscape:
    steps = np.linspace(-1.0, 4.0, 21)
    return Landscape(
        steps=steps,
        losses=1.5 - 0.2 * steps + 0.05 * steps**2,
        diverged=(steps > 3.0).astype(float),
        gradient=np.ones(4),
        sample_gradients=np.ones((16, 4)),
        gradient_norm=2.0,
        cosines=np.linspace(-0.2, 0.95, 16),
        half_cosine=0.912,
        jump_ratio=3.25,
    )


def figures(monkeypatch, tmp_path) -> dict:
    """``{file name: Figure}`` of every ``save_*`` of the module, with the titles the commands pass."""
    made = {}
    monkeypatch.setattr(plotting, "save_figure", lambda fig, path: made.setdefault(path.name, fig) and path)
    plotting.save_simulation_figures(trajectory(), tmp_path, "paper")  # simulate: the scenario's name
    every = list(dict.fromkeys(field for state in STATES.values() for field in state._fields))  # each law's
    made["adaptation_every.png"] = plotting.adaptation_figure(trajectory(every), "paper")
    made["adaptation_none.png"] = plotting.adaptation_figure(trajectory(se3.SE3State._fields), "paper")
    cols, t = columns()
    plotting.save_study_figures(cols, t, [3, 7, 11], tmp_path, "paper")  # study_dir: the scenario's name
    study = {"default": (cols, t), "tuned": columns(diverged=0)}
    runs = {"default": trajectory(), "tuned": trajectory()}
    plotting.save_tuning_figures(history(), study, runs, tmp_path)
    made["loss_wide.png"] = plotting.loss_figure(history(span=60.0))
    made["loss_unvalidated.png"] = plotting.loss_figure(history(validate_every=100))
    made["diagnostics.png"] = plotting.landscape_figure(landscape())
    compared = {"qabc_qasmc": trajectory(), "euler_fts": trajectory(), "se3": trajectory()}
    made["errors_paper.png"] = plotting.comparison_errors_figure(compared, title="paper")  # comparison: the stem
    made["fig7_paper.png"] = plotting.euler_quaternion_figure(compared["euler_fts"], compared["qabc_qasmc"], "paper")
    for fig in made.values():
        FigureCanvasAgg(fig)
        fig.draw_without_rendering()  # the layout, the legends' places and the 3-D projection
    return made


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    with pytest.MonkeyPatch.context() as patch:
        return figures(patch, tmp_path_factory.mktemp("figures"))


def test_every_command_figure_is_checked(made):
    assert set(made) >= {
        "tracking.png", "errors.png", "inputs.png", "envelopes.png", "worst.png", "metrics.png",
        "loss.png", "gains.png", "trajectory.png", "adaptation_every.png", "adaptation_none.png",
    }  # fmt: skip


def _labelled(ax, name: str) -> str:
    """The ``name`` ("x" or "y") label of ``ax``, or that of an axes sharing this axis with it (a
    column of panels labels the shared time axis once, under the bottom one)."""
    shared = getattr(ax, f"get_shared_{name}_axes")().get_siblings(ax)
    return next((text for other in shared if (text := getattr(other, f"get_{name}label")())), "")


@pytest.mark.parametrize("name", ["x", "y"])
def test_every_axis_that_shows_data_has_a_unit(made, name):
    missing = [
        (file, i, _labelled(ax, name))
        for file, fig in made.items()
        for i, ax in enumerate(fig.axes)
        if ax.has_data() and not UNIT.search(_labelled(ax, name))
    ]
    if name == "y":  # and the height of a 3-D view
        three_d = [(f, i, ax) for f, fig in made.items() for i, ax in enumerate(fig.axes) if ax.name == "3d"]
        missing += [(f, i, ax.get_zlabel()) for f, i, ax in three_d if not UNIT.search(ax.get_zlabel())]
    assert not missing


def test_each_estimate_and_tuned_gain_has_its_unit(made):
    """The unit on each estimate's axis is the one of its controller's docstring; each gain's the
    one of its scenario key."""
    expected = {
        "psi_hat": "[1/s]",
        "Lambda_hat": "[N m]",
        "mass_hat": "[kg]",
        "k_hat": "[rad/s^2]",
        "integral": "[m s]",
    }
    labels = [ax.get_ylabel() for ax in made["adaptation_every.png"].axes if ax.has_data()]
    assert [label[label.index("[") :] for label in labels] == list(expected.values())
    assert not any(ax.has_data() for ax in made["adaptation_none.png"].axes)  # SE(3): no estimates
    gains = {ax.get_title(): ax.get_ylabel() for ax in made["gains.png"].axes if ax.has_data()}
    keys = {"theta": "position", "eta": "position", "psi_hat0": "position", "gamma1": "attitude", "mu1": "attitude"}
    keys["lambda"] = "attitude"  # the field lam
    assert gains == {
        f"{loop}.{ALIASES.get(key, key)}": f"{key} [{SCENARIO_SECTIONS[f'controller.{loop}'][key].unit}]"
        for key, loop in keys.items()
    }
    prefix = {"controller.position": "position.", "controller.attitude": "attitude.", "controller.euler": "attitude."}
    for key, section in TUNABLE.items():  # every gain a tuning can name, by its path in the gains pytree
        unit = "-" if key == "power" else SCENARIO_SECTIONS[section][key].unit
        assert plotting.gain_key(prefix.get(section, "") + ALIASES.get(key, key)) == (key, unit)


def _data_extent(ax) -> Bbox | None:
    """The display extent of the lines, bands, markers and bars of ``ax`` (None if it draws none)."""
    boxes = [line.get_transform().transform_path(line.get_path()).get_extents() for line in ax.get_lines()]
    for collection in ax.collections:
        if isinstance(collection, PathCollection):  # scatter markers, at their offsets
            points = collection.get_offset_transform().transform(collection.get_offsets())
            boxes.append(Bbox([points.min(axis=0), points.max(axis=0)]))
        else:
            boxes += [collection.get_transform().transform_path(p).get_extents() for p in collection.get_paths()]
    boxes += [patch.get_transform().transform_path(patch.get_path()).get_extents() for patch in ax.patches]
    return Bbox.union(boxes) if boxes else None


def test_no_legend_covers_the_data(made):
    """Each legend lies inside the figure and outside the extent of every axes' lines, bands,
    markers and bars, in display coordinates."""
    covered = []
    for file, fig in made.items():
        renderer = fig.canvas.get_renderer()
        for legend in [ax.get_legend() for ax in fig.axes if ax.get_legend()] + list(fig.legends):
            box = legend.get_window_extent(renderer)
            inside = fig.bbox.x0 <= box.x0 and box.x1 <= fig.bbox.x1 and fig.bbox.y0 <= box.y0 and box.y1 <= fig.bbox.y1
            under = [i for i, ax in enumerate(fig.axes) if (extent := _data_extent(ax)) and box.overlaps(extent)]
            if under or not inside:
                covered.append((file, under, inside, [t.get_text() for t in legend.get_texts()]))
    assert not covered


def _titles(fig) -> list:
    return [t for t in [fig.get_suptitle(), *(ax.get_title() for ax in fig.axes)] if t]


def test_titles_say_each_thing_once(made):
    """At most one parenthesised group, and no number or word of five letters or more twice."""
    for file, fig in made.items():
        for title in _titles(fig):
            assert len(re.findall(r"\(", title)) <= 1, (file, title)
            numbers = re.findall(r"\d+(?:\.\d+)?", title)
            words = [w.lower() for w in re.findall(r"[A-Za-z][A-Za-z'-]{4,}", title)]
            assert len(numbers) == len(set(numbers)) and len(words) == len(set(words)), (file, title)
    assert made["metrics.png"].get_suptitle().count("16") == 1


def test_log_axes_have_readable_ticks(made):
    """Every log axis labels at least three ticks in view, with no gap between labels (or a label
    and an end of the axis) of more than half the axis."""
    for file, fig in made.items():
        for i, ax in enumerate(fig.axes):
            for axis in (ax.xaxis, ax.yaxis):
                if axis.get_scale() != "log" or not ax.has_data():
                    continue
                low, high = sorted(axis.get_view_interval())
                locs = [
                    loc
                    for which in ("major", "minor")
                    for loc, text in zip(
                        getattr(axis, f"get_{which}_locator")()(),
                        getattr(axis, f"get_{which}_formatter")().format_ticks(
                            getattr(axis, f"get_{which}_locator")()()
                        ),
                    )
                    if low <= loc <= high and text
                ]
                edges = np.log10(np.sort([low, *locs, high]))
                assert len(locs) >= 3 and np.max(np.diff(edges)) <= 0.5 * (edges[-1] - edges[0]), (file, i, locs)


def test_the_torque_after_the_transient_fills_a_panel_of_its_own(made):
    """The 0.5 N m oscillation after the 110 N m transient spans a quarter of some torque panel's height."""
    spans = []
    for ax in made["inputs.png"].axes:
        if "torque" in ax.get_ylabel():
            low, high = ax.get_ylim()
            late = [
                line.get_ydata()[np.asarray(line.get_xdata()) > 10.0]
                for line in ax.get_lines()
                if len(line.get_xdata()) > 2
            ]
            late = np.concatenate([np.asarray(v, float) for v in late])
            spans.append((late.max() - late.min()) / (high - low))
    assert max(spans) > 0.25, spans


def test_the_tuning_loss_shows_training_and_validation_apart(made):
    """Training and validation losses (different horizons and steps) are on axes of their own, each
    saying which it is."""
    axes = [ax for ax in made["loss.png"].axes if ax.has_data()]
    assert len(axes) == 2
    assert ["training" in ax.get_ylabel() for ax in axes] == [True, False]
    assert ["validation" in ax.get_ylabel() for ax in axes] == [False, True]
