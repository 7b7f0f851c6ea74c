"""``jaxquad worst-case``: its files, the worst case written as a scenario that ``jaxquad simulate`` flies
to the cost it reports, a resumed search equal to an uninterrupted one, and bad input refused in one
line before anything is traced or compiled."""

import json
import pickle
import shutil
import time
import tomllib

import jax
import numpy as np
import pytest
from cli_helpers import SETS, _float64_after_each_command  # noqa: F401 (an autouse fixture)
from matplotlib.backends.backend_agg import FigureCanvasAgg
from test_figures import UNIT, _data_extent, _labelled, trajectory

from jaxquad.app import cli, worst_case_figures, worst_case_study
from jaxquad.config import worst_case_plan
from jaxquad.studies import worst_case

# A search of 2 gradient iterations over 4 knots of mass and force on a 2 s horizon, ranked against
# 8 samples of each Monte Carlo stream (one batch each), of the PID law: its programs trace in half the
# time of the paper's cascade (about 10 s against 20 s for the search's), which the command handles alike.
SEARCH = [
    *SETS,
    *("--set", "controller.kind='pid'"),
    *("--set", "worst_case.iterations=2", "--set", "worst_case.budget=0", "--set", "worst_case.knots=4"),
    *("--set", "worst_case.horizon=2", "--set", "worst_case.samples=8", "--set", "worst_case.batch=8"),
    *("--set", "worst_case.restarts=2"),
]
FILES = ("run.json", "checkpoint.pkl", "summary.json", "worst.toml", "trajectory.npz")
FIGURES = ("signals.png", "response.png", "search.png")
COMPILE_EVENTS = "/jax/core/compile/"  # JAX's tracing, lowering and compiling durations


def _main(capsys, *args) -> tuple:
    """``(exit code, the non-empty stderr lines)`` of ``jaxquad ARGS`` run in this process."""
    capsys.readouterr()
    try:
        code = cli.main([str(a) for a in args])
    except SystemExit as stop:  # the argument parser's refusal
        code = stop.code
    return code, [line for line in capsys.readouterr().err.splitlines() if line.strip()]


def _summary(folder) -> dict:
    return json.loads((folder / "summary.json").read_text())


@pytest.fixture(scope="module")
def searched(tmp_path_factory):
    """The folder of one uninterrupted run of SEARCH."""
    folder = tmp_path_factory.mktemp("worst_case") / "run"
    assert cli.main(["worst-case", *SEARCH, "--out", str(folder)]) == 0
    jax.config.update("jax_enable_x64", True)
    return folder


def test_the_run_writes_its_files_and_a_summary_that_holds_together(searched):
    assert all((searched / name).is_file() for name in FILES + FIGURES)
    summary = _summary(searched)
    assert summary["objective"] == "pos_rms_window" and summary["method"] == "gradient"
    assert summary["channels"] == ["mass", "force.x", "force.y", "force.z"] and summary["dims"] == 16
    weight = 3.5 * 9.8  # the paper vehicle's m0 g [N]; the default bounds: 0.2 of m0 and of m0 g
    assert summary["bounds"]["mass"] == {"bound": 0.2, "unit": "-"}
    assert summary["bounds"]["force.z"] == {"bound": 0.2 * weight, "unit": "N"}
    for label, knots in summary["knots"].items():  # v = b sin z: inside the box
        assert len(knots) == 4 and max(abs(v) for v in knots) <= summary["bounds"][label]["bound"]
    assert summary["iterations"] == 2 and summary["evaluations"] == 4  # 2 restarts, each scored twice
    costs = [cost for _, cost in summary["curve"]]
    assert costs == sorted(costs) and costs[-1] == summary["worst_cost"]  # the best so far, kept
    assert summary["confirmed_ratio"] == summary["worst_cost_float64"] / summary["worst_cost"]
    assert abs(summary["confirmed_ratio"] - 1.0) < 0.01 and not summary["diverged_float64"]
    for rank in summary["rank"].values():
        assert rank["samples"] == 8 and rank["diverged"] == 0 and 0 <= rank["above"] <= 8
        assert rank["median"] <= rank["p999"] <= rank["max"]
        assert (rank["above"] == 8) == (summary["worst_cost"] > rank["max"])
    with np.load(searched / "trajectory.npz") as trajectory:  # the float64 run at the scenario's own step
        assert 2.0 - 0.01 < trajectory["t"][-1] < 2.0 and trajectory["pos"].dtype == np.float64


def test_worst_toml_flies_to_the_float64_cost(searched, tmp_path, capsys):
    """``jaxquad simulate`` flies the file through other programs than the command's re-flight
    (``time_loop.chunked`` against ``Simulator.run``), from knots written and read back as float64 text:
    measured equal bit for bit; asserted to 1e-12 relative, which a knot rounded to float32 (about
    1e-8) or another step breaks."""
    worst = tomllib.loads((searched / "worst.toml").read_text())
    assert worst["truth"]["mass"]["kind"] == "knots" and worst["disturbance"]["force"]["kind"] == "knots"
    assert worst["truth"]["mass"]["values"] == _summary(searched)["knots"]["mass"]
    code, lines = _main(capsys, "simulate", "--config", searched / "worst.toml", "--x64", "--out", tmp_path / "sim")
    assert code == 0, lines
    flown = _summary(tmp_path / "sim")["metrics"]["pos_rms_window"]
    assert flown == pytest.approx(_summary(searched)["worst_cost_float64"], rel=1e-12, abs=0.0)


def test_a_resumed_search_equals_an_uninterrupted_one(searched, tmp_path, capsys, monkeypatch):
    save = worst_case_study.Checkpoints.save

    def save_then_stop(self, state):
        save(self, state)
        if state.iteration == 1:
            raise KeyboardInterrupt

    folder = tmp_path / "resumed"
    monkeypatch.setattr(worst_case_study.Checkpoints, "save", save_then_stop)
    code, lines = _main(capsys, "worst-case", *SEARCH, "--out", folder)
    assert code == 130 and "resume with" in lines[-1] and not (folder / "summary.json").exists()
    first = _checkpoint(folder)["state"].curve[0]  # (seconds, cost) of the interrupted run's iteration
    monkeypatch.setattr(worst_case_study.Checkpoints, "save", save)
    code, lines = _main(capsys, "worst-case", *SEARCH, "--out", folder, "--resume")
    assert code == 0, lines
    resumed, uninterrupted = _summary(folder), _summary(searched)
    # It continued: its first point is the interrupted run's, and it ran the second iteration only.
    assert resumed["curve"][0] == list(first) != uninterrupted["curve"][0]
    assert not any("gradient  iteration=1/2" in line for line in lines)
    assert resumed["worst_cost"] == uninterrupted["worst_cost"] and resumed["knots"] == uninterrupted["knots"]
    for key in ("worst_cost_float64", "evaluations", "rank"):
        assert resumed[key] == uninterrupted[key], key


def _checkpoint(folder) -> dict:
    return pickle.loads((folder / worst_case_study.CHECKPOINT).read_bytes())


@pytest.mark.parametrize(
    "tamper, problem",
    [
        (lambda record: {**record, "setup": {**record["setup"], "worst_case.seed": 1}}, "a checkpoint of another"),
        (lambda record: None, "the checkpoint cannot be read"),
    ],
)
def test_a_checkpoint_of_another_set_up_or_unreadable_is_refused(searched, tamper, problem, tmp_path, capsys):
    folder = tmp_path / "copy"
    shutil.copytree(searched, folder)
    record = tamper(_checkpoint(folder))
    (folder / worst_case_study.CHECKPOINT).write_bytes(b"not a pickle" if record is None else pickle.dumps(record))
    code, lines = _main(capsys, "worst-case", *SEARCH, "--out", folder, "--resume")
    assert code == 2 and len(lines) == 1 and lines[0].startswith(f"jaxquad worst-case: error: {folder}"), lines
    assert problem in lines[0] and ("worst_case.seed" in lines[0]) == (record is not None)


@pytest.fixture
def compile_events():
    """The names of JAX's tracing and compiling events while the test runs."""
    seen: list = []
    listener = lambda name, _seconds, **_: seen.append(name) if name.startswith(COMPILE_EVENTS) else None
    jax.monitoring.register_event_duration_secs_listener(listener)
    yield seen
    jax.monitoring.unregister_event_duration_listener(listener)


@pytest.mark.parametrize(
    "args, line",
    [
        (["--budget", "-1"], "jaxquad worst-case: error: --budget = -1: expected a finite number >= 0"),
        (
            ["--set", "worst_case.bounds.mass=0", "--set", "worst_case.bounds.force=0"],
            "jaxquad worst-case: error: worst_case.bounds = {mass = 0, force = 0}: expected a bound > 0 for at "
            "least one of mass, inertia, force, torque",
        ),
        (["--method", "nope"], "jaxquad worst-case: error: --method = 'nope': expected one of"),
    ],
)
def test_bad_input_is_one_line_before_anything_is_traced(args, line, tmp_path, capsys, compile_events, monkeypatch):
    monkeypatch.setattr(worst_case_plan, "plan", lambda *a, **k: pytest.fail("the search was built"))
    tic = time.perf_counter()
    code, lines = _main(capsys, "worst-case", *SEARCH, *args, "--out", tmp_path / "out")
    assert code == 2 and len(lines) == 1 and lines[0].startswith(line), lines
    assert compile_events == [] and not (tmp_path / "out").exists()
    assert time.perf_counter() - tic < 10.0


def test_the_figures_label_every_axis_and_leave_the_data_uncovered():
    """The three figures, from synthetic runs and a box of three channels (torque's bounds differ by
    axis): a unit on every axis that shows data, legends off the data, at most one parenthesis in a
    title, one pair of bound lines per distinct bound."""
    box = worst_case.Box(("mass", "force", "torque"), (0.2, 6.86, 6.86, 6.86, 1.0, 1.0, 1.75), 5, 20.0)
    times = np.linspace(0.0, 20.0, 101)
    paths = np.asarray(box.bound)[:, None] * np.sin(np.linspace(0.0, 3.0, 101))[None, :]
    knots = np.asarray(box.bound)[:, None] * np.sin(np.linspace(0.0, 3.0, 5))[None, :]
    rank = {"samples": 8, "above": 8, "diverged": 0, "max": 1.5, "median": 1.0, "p999": 1.49}
    summary = {"method": "gradient", "objective": "pos_rms_window", "dims": 35, "worst_cost_float64": 2.0}
    summary |= {"curve": [[10.0 + i, 1.0 + 0.1 * i] for i in range(10)], "rank": {"mc_uniform": rank}}
    made = {
        "signals": worst_case_figures.signals_figure(box, times, paths, knots, "paper"),
        "response": worst_case_figures.response_figure({"worst case": trajectory(), "own": trajectory()}, "paper"),
        "search": worst_case_figures.search_figure(summary, "paper"),
    }
    for name, fig in made.items():
        FigureCanvasAgg(fig)
        fig.draw_without_rendering()
        renderer = fig.canvas.get_renderer()
        for ax in fig.axes:
            assert ax.has_data() and UNIT.search(_labelled(ax, "x")) and UNIT.search(_labelled(ax, "y")), name
            extents = [extent for other in fig.axes if (extent := _data_extent(other))]
            legend = ax.get_legend()
            assert legend is None or not any(legend.get_window_extent(renderer).overlaps(e) for e in extents), name
        assert fig.get_suptitle().count("(") <= 1, name
    bounds = [
        [t.get_text() for t in ax.get_legend().get_texts() if t.get_text().startswith("bound")]
        for ax in made["signals"].axes
    ]
    assert bounds == [["bound"], ["bound"], ["bound x, y", "bound z"]]
    units = [label[label.index("[") :] for label in (ax.get_ylabel() for ax in made["response"].axes)]
    assert units == ["[m]", "[deg]", "[1/s]", "[N m]", "[kg]"]  # the errors, then psi_hat, Lambda_hat, mass_hat
