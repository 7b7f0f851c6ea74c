"""What the commands print and write: every metric with its unit, progress that reads well in a log
file, a one-chunk study's progress inside the chunk, and a trajectory recorded less often with the
same metrics."""

import json
import typing
from io import StringIO
from types import SimpleNamespace

import numpy as np
import pytest
from cli_helpers import SETS, SHORT, _float64_after_each_command  # noqa: F401 (an autouse fixture)

from jaxquad.app import cli, progress, study_dir
from jaxquad.app.commands import compare as compare_command
from jaxquad.app.commands import simulate as simulate_command
from jaxquad.app.commands import tune as tune_command
from jaxquad.config import scenario
from jaxquad.controllers.cascade import CascadeState
from jaxquad.sim.metrics import Metrics
from jaxquad.studies import montecarlo


def _declared() -> dict:
    """The unit of each metric of the default (cascade) law as its NamedTuples declare it: the
    ``Annotated`` metadata of Metrics' fields and of CascadeState's (``estimates_final.*``)."""
    units = {}
    for owner, prefix in ((Metrics, ""), (CascadeState, "estimates_final.")):
        for name, hint in typing.get_type_hints(owner, include_extras=True).items():
            if typing.get_origin(hint) is typing.Annotated:
                units[prefix + name] = typing.get_args(hint)[1]
    return units


def _main(capsys, *args) -> tuple:
    """``(stdout, stderr)`` of ``jaxquad ARGS`` run in this process, which must exit with 0."""
    capsys.readouterr()
    assert cli.main([str(a) for a in args]) == 0
    captured = capsys.readouterr()
    return captured.out, captured.err


EULER = ["integration.method=euler"]  # the short scenario in one field evaluation a step: quicker to compile
QUICK = [*SETS, "--set", EULER[0]]


def _rows(out: str, names) -> dict:
    """The printed table's rows of the metrics ``names``, by name."""
    return {line.split()[0]: line for line in out.splitlines() if line.split() and line.split()[0] in names}


class _Terminal(StringIO):
    def isatty(self):
        return True


UPDATES = 23  # shown 1 s apart, at t = 0 ... 22 s


def _simulate(stream, clock):
    report = simulate_command._progress_printer(10 * (UPDATES - 1), 0.001, stream, clock)
    return lambda i: report(10 * i), lambda: None  # the last step ends the line


def _study(stream, clock):
    printer = study_dir.ProgressPrinter(stream, clock)
    done = lambda i: montecarlo.ChunkDone(0, 1, 4 * i, 4 * i, False, 22.0)
    block = lambda i: printer.block(montecarlo.BlockDone(0, 1, i, UPDATES - 1, 4 * i, 4 * (UPDATES - 1)))
    return lambda i: printer(done(i)) if i == UPDATES - 1 else block(i), lambda: None


def _tune(stream, clock):
    line = progress.Line(stream, clock)
    report = tune_command._tune_printer(UPDATES, line)
    return lambda i: report({"iteration": i + 1, "loss": 1.0, "grad_norm": 0.5, "seconds": float(i)}), line.end


def _compare(stream, clock):
    line = progress.Line(stream, clock)
    report = compare_command._progress(0.0, "header", line)
    row = SimpleNamespace(scenario="paper", controller="qasmc", gains="default")
    return lambda i: report(i, UPDATES, row), line.end


DISPLAYS = {"simulate": _simulate, "montecarlo": _study, "tune": _tune, "compare": _compare}


@pytest.mark.parametrize("command", DISPLAYS)
def test_progress_in_a_log_file_is_one_line_per_interval_and_the_last(command):
    """Updates 1 s apart, to a stream that is no terminal: no carriage return, a full line at t = 0,
    5, 10, 15 and 20 s (``INTERVAL``) and the last update (t = 22 s) when the progress ends."""
    assert progress.INTERVAL == 5.0
    now, stream = [0.0], StringIO()
    show, end = DISPLAYS[command](stream, lambda: now[0])
    shown = []
    for i in range(UPDATES):
        show(i)
        now[0] += 1.0
        shown.append(stream.getvalue().splitlines()[-1] if stream.getvalue() else None)
    end()
    text = stream.getvalue()
    lines = [line for line in text.splitlines() if line != "header"]
    assert "\r" not in text and text.endswith("\n")
    assert len(lines) == 6 and lines[:5] == [shown[i] for i in (0, 5, 10, 15, 20)]
    assert lines[-1] not in lines[:5]  # the update at t = 22 s, held back until the end


@pytest.mark.parametrize("command", DISPLAYS)
def test_progress_on_a_terminal_is_one_line_redrawn(command):
    now, stream = [0.0], _Terminal()
    show, end = DISPLAYS[command](stream, lambda: now[0])
    for i in range(UPDATES):
        show(i)
        now[0] += 1.0
    end()
    text = stream.getvalue().replace("header\n", "")
    assert text.count("\r") == UPDATES and text.count("\n") == 1 and text.endswith("\n")


def test_a_one_chunk_study_shows_progress_inside_its_chunk_with_the_same_bits_and_units(tmp_path, capsys, monkeypatch):
    """With every block reporting (``REPORT_SAMPLE_STEPS`` 0) and every update written, a study of one
    chunk of 128 float64 samples (two blocks of 64) shows each block as it starts, then the chunk; its
    samples are those of the study whose short blocks do not report, bit for bit; its table and
    summary.json give each metric's declared unit."""
    monkeypatch.setattr(montecarlo, "REPORT_SAMPLE_STEPS", 0)
    monkeypatch.setattr(progress, "INTERVAL", 0.0)
    out, err = _main(capsys, "montecarlo", "--x64", "--samples", "128", *QUICK, "--out", tmp_path / "study")
    lines = [line.strip() for line in err.splitlines() if line.strip().startswith("chunk 1/1")]
    assert len(lines) == 3 and lines[0] == "chunk 1/1  block 1/2  0/128 samples"
    assert lines[1].startswith("chunk 1/1  block 2/2  64/128 samples  ") and lines[1].endswith(" s")
    assert lines[2].startswith("chunk 1/1  128/128 samples  (compiled and ran in") and "samples/s  ETA 0 s" in lines[2]

    summary = json.loads((tmp_path / "study" / "summary.json").read_text())
    declared = _declared()
    assert summary["units"] == {name: declared[name] for name in summary["metrics"]}
    assert "estimates_final.psi_hat" in summary["units"] and summary["units"]["pos_rms_window"] == "m"
    rows = _rows(out, summary["units"])
    assert len(rows) == 6 and out.splitlines()[1].endswith("  unit")
    for name, line in rows.items():
        assert line.endswith(f"  {summary['units'][name]}"), line

    monkeypatch.undo()
    events: list = []
    quiet = study_dir.run(
        scenario.load(overrides=[*SHORT, *EULER, "montecarlo.samples=128"]), blocks_progress=events.append
    )
    assert events == []  # 64 lanes x 500 steps: below REPORT_SAMPLE_STEPS, no callback compiled in
    with np.load(tmp_path / "study" / "samples.npz") as reported:
        assert set(reported.files) == {*quiet.columns, "t"}
        for name, column in quiet.columns.items():
            np.testing.assert_array_equal(reported[name], column, err_msg=name)


def test_simulate_units_and_record_every(tmp_path, capsys):
    """The table and summary.json give each metric's declared unit. ``--record-every 0.01`` keeps
    every 10th of the 500 records (of a 1 ms step) and summary.json gives output.log_every = 10; the
    metrics still use every step. The two loop bodies that XLA compiles for a logged step and the
    steps between records round differently in the last bits (as with output.log_every itself):
    the records and metrics agree to 1e-12."""
    out, _ = _main(capsys, "simulate", "--x64", *QUICK, "--out", tmp_path / "every")
    _main(capsys, "simulate", "--x64", *QUICK, "--out", tmp_path / "tenth", "--record-every", "0.01")
    every, tenth = (json.loads((tmp_path / d / "summary.json").read_text()) for d in ("every", "tenth"))
    declared = _declared()
    assert every["units"] == tenth["units"] == {name: declared[name] for name in every["metrics"]}
    assert set(every["metrics"]) == set(declared)
    spot = {"pos_rms": "m", "att_max_deg": "deg", "torque_variation_rate": "N m/s", "estimates_final.mass_hat": "kg"}
    assert {name: every["units"][name] for name in spot} == spot
    rows = _rows(out, every["units"])
    assert rows.keys() == every["units"].keys()
    for name, unit in every["units"].items():
        assert rows[name].endswith(f"  {unit}"), rows[name]

    assert [scenario.validate(s["config"]).output.log_every for s in (every, tenth)] == [1, 10]
    for name, value in every["metrics"].items():
        if isinstance(value, (bool, str)):  # diverged, and a time without a value ("n/a")
            assert tenth["metrics"][name] == value, name
        else:
            np.testing.assert_allclose(tenth["metrics"][name], value, rtol=1e-12, err_msg=name)
    full, decimated = (np.load(tmp_path / d / "trajectory.npz") for d in ("every", "tenth"))
    assert full["t"].shape == (500,) and decimated["t"].shape == (50,) and full.files == decimated.files
    np.testing.assert_array_equal(decimated["t"], full["t"][::10])
    for name in full.files:
        np.testing.assert_allclose(decimated[name], full[name][::10], rtol=1e-12, atol=1e-12, err_msg=name)


def test_record_every_that_is_no_multiple_of_the_step_is_refused(tmp_path, capsys):
    capsys.readouterr()
    assert cli.main(["simulate", *SETS, "--out", str(tmp_path / "run"), "--record-every", "0.0015"]) == 2
    assert capsys.readouterr().err.splitlines() == [
        "jaxquad simulate: error: --record-every = 0.0015: expected a multiple of the step 0.001 s that "
        "divides the duration 0.5 s"
    ]


def test_tune_help_says_what_it_does(capsys):
    with pytest.raises(SystemExit):
        cli.main(["tune", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "gradient descent" not in text and "tune.method" in text and "CMA-ES" in text
