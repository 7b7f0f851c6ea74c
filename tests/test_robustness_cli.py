"""Options honoured or refused in one line, never ignored or misreported, and failures that are no
longer quiet: a study where every sample diverges, a coordinator that never answers and SIGTERM."""

import json
import shlex
import signal
import socket
import subprocess
import sys
import time
import warnings

import jax
import pytest
from cli_helpers import SETS, _float64_after_each_command  # noqa: F401 (an autouse fixture)

from jaxquad import __version__
from jaxquad.app import cli


def _main(capsys, *args) -> tuple:
    """``(exit code, the non-empty stderr lines, stdout)`` of ``jaxquad ARGS`` run in this process;
    a refusal of the argument parser counts as its exit code."""
    capsys.readouterr()
    try:
        code = cli.main([str(a) for a in args])
    except SystemExit as stop:
        code = stop.code
    out, err = capsys.readouterr()
    return code, [line for line in err.splitlines() if line.strip()], out


def _refused(capsys, line: str, *args) -> None:
    code, lines, out = _main(capsys, *args)
    assert (code, lines, out) == (2, [f"jaxquad {args[0]}: error: {line}"], "")


# What the user gave, as given --------------------------------------------------------------------

EMPTY = "expected a path, not an empty string"


@pytest.mark.parametrize(
    "args, option",
    [
        (("simulate", "--config", ""), "--config"),
        (("simulate", "--out", ""), "--out"),
        (("simulate", "--gains", ""), "--gains"),
        (("simulate", "--study", ""), "--study"),
        (("montecarlo", "--config", ""), "--config"),
        (("montecarlo", "--out", ""), "--out"),
        (("tune", "--config", ""), "--config"),
        (("tune", "--out", ""), "--out"),
        (("compare", "--config", ""), "--config"),
        (("compare", "--out", ""), "--out"),
    ],
)
def test_an_empty_path_is_refused_naming_its_option_not_shown_as_the_current_directory(
    tmp_path, capsys, monkeypatch, args, option, no_log
):
    monkeypatch.chdir(tmp_path)
    _refused(capsys, f"argument {option}: {EMPTY}", *args)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["logs"]


def test_a_value_argparse_refuses_is_one_line_without_the_usage(capsys):
    _refused(capsys, "argument --samples: invalid int value: 'ten'", "montecarlo", "--samples", "ten")


def _study(tmp_path, samples: int = 6):
    """A directory with a study record of ``samples`` samples (``study_dir.read_study`` reads no more)."""
    folder = tmp_path / "study"
    folder.mkdir()
    keys = ("fingerprint", "seed", "chunk_size", "platform", "config", "settings")
    record = {**dict.fromkeys(keys, 0), "samples": samples, "dtype": "float32", "jaxquad_version": __version__}
    (folder / "study.json").write_text(json.dumps(record))
    return folder


def test_a_study_without_a_sample_or_with_another_dtype_is_refused_saying_why(tmp_path, capsys, no_log):
    folder = _study(tmp_path)
    _refused(capsys, "--sample: required with --study (an integer in [0, 6))", "simulate", "--study", folder)
    _refused(
        capsys,
        "--sample = 6: expected an integer in [0, 6) (the study's samples)",
        "simulate",
        "--study",
        folder,
        "--sample",
        "6",
    )
    line = "--x64: the study fixes the dtype (float32); leave --x64 out"
    _refused(capsys, line, "simulate", "--study", folder, "--sample", "0", "--x64")
    assert sorted(p.name for p in folder.iterdir()) == ["study.json"]


@pytest.mark.parametrize(
    "args, line",
    [
        (("--samples", "0"), "--samples = 0: expected an integer >= 1"),
        (("--chunk-size", "-2"), "--chunk-size = -2: expected an integer >= 1"),
        (("--coordinator-timeout", "5"), "--coordinator-timeout = 5: expected only with --coordinator"),
        (
            (
                "--coordinator",
                "127.0.0.1:1234",
                "--num-processes",
                "2",
                "--process-id",
                "1",
                "--coordinator-timeout",
                "0",
            ),
            "--coordinator-timeout = 0: expected seconds from 1 to 86400 (a day)",
        ),
    ],
)
def test_a_study_option_is_refused_as_the_user_typed_it(tmp_path, capsys, args, line, no_log):
    _refused(capsys, line, "montecarlo", *SETS, *args, "--out", tmp_path / "mc")
    assert not (tmp_path / "mc").exists()


def test_devices_that_cannot_act_in_a_running_jax_are_refused_not_ignored(tmp_path, capsys, monkeypatch, no_log):
    monkeypatch.setenv("XLA_FLAGS", "")  # the command sets it for JAX, which has read it already
    asked = jax.device_count() + 1
    line = (
        f"--devices = {asked}: JAX started in this process with {jax.device_count()} CPU device(s) before the "
        "option could act (XLA reads it once); run jaxquad as a new process"
    )
    _refused(capsys, line, "montecarlo", *SETS, "--devices", asked, "--out", tmp_path / "mc")
    assert not (tmp_path / "mc").exists()


# Failures that say what happened -----------------------------------------------------------------


def test_a_study_where_every_sample_diverges_says_so_and_draws_its_figures_without_a_warning(tmp_path, capsys):
    folder = tmp_path / "mc"
    diverging = ["--set", "divergence.max_speed=0.001", "--set", "output.figures=true"]
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        code, lines, out = _main(
            capsys, "montecarlo", "--x64", "--samples", "3", "--chunk-size", "8", *SETS, *diverging, "--out", folder
        )
    assert code == 0, lines
    assert [str(w.message) for w in caught] == []
    assert lines[0].endswith(f"into {folder}; 3 samples in one chunk of 3 (not 8: more than the samples need)")
    assert "samples 3, diverged 3 (100.00 %" in out
    assert out.splitlines()[-1] == "  worst by pos_rms_window: none (all diverged)"
    assert {"envelopes.png", "worst.png", "metrics.png"} <= {p.name for p in folder.iterdir()}


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.mark.parametrize("process", [0, 1])
def test_a_coordinator_that_never_answers_is_waited_for_aloud_then_given_up_in_one_line(tmp_path, process):
    address = f"127.0.0.1:{_free_port()}"
    args = [
        "--coordinator",
        address,
        "--num-processes",
        "2",
        "--process-id",
        str(process),
        "--coordinator-timeout",
        "2",
    ]
    tic = time.monotonic()
    done = subprocess.run(
        [sys.executable, "-m", "jaxquad.app.cli", "montecarlo", *SETS, *args, "--out", str(tmp_path / "mc")],
        capture_output=True,
        text=True,
        timeout=120,
        env={**__import__("os").environ, "JAX_COORDINATOR_BIND_ADDRESS": address},
    )
    whom = (
        f"the other 1 process(es) to join it at {address}"
        if process == 0
        else f"the coordinator, process 0 of 2, at {address}"
    )
    assert done.returncode == 1 and time.monotonic() - tic < 60
    assert [line for line in done.stderr.splitlines() if line.strip()] == [
        f"jaxquad montecarlo: process {process} of 2 waits up to 2 s for {whom}",
        f"jaxquad montecarlo: stopped waiting: {whom} did not answer within 2 s; start every process of the study "
        "with the same --coordinator and --num-processes, or raise --coordinator-timeout",
    ]
    assert not (tmp_path / "mc").exists()


def test_sigterm_stops_a_study_with_the_interrupt_line_and_where_to_resume(tmp_path):
    folder = tmp_path / "mc"
    args = ["--x64", "--samples", "400", "--chunk-size", "2", *SETS, "--out", str(folder)]
    proc = subprocess.Popen(
        [sys.executable, "-m", "jaxquad.app.cli", "montecarlo", *args], stderr=subprocess.PIPE, text=True
    )
    header = proc.stderr.readline()
    assert header.startswith("jaxquad montecarlo: scenario"), header
    time.sleep(0.5)  # past the note of where it is (set just after the header)
    proc.send_signal(signal.SIGTERM)
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 128 + signal.SIGTERM
    lines = [line for line in err.splitlines() if line.strip()]
    again = "jaxquad montecarlo " + shlex.join(args)
    assert lines[-1].startswith("jaxquad montecarlo: stopped by SIGTERM ")
    assert lines[-1].endswith(f"; resume with: {again}")
    assert "Traceback" not in err and json.loads((folder / "run.json").read_text())["complete"] is False
