"""A Monte Carlo study run by two processes (``jax.distributed``, CPU collectives) equals, bit for bit,
the study of one process with as many devices; only process 0 prints the results and writes the files."""

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from jaxquad.app import cli

ROOT = Path(__file__).resolve().parents[1]
TIMEOUT = 240  # [s] for the processes started at once; the runs of this module take about 55 s of CPU time
# A short, cheap closed loop: what is checked is how the chunks travel, not the control law.
SETS = [
    "controller.kind='pid'",
    "integration.method='euler'",
    "reference.kind='setpoint'",
    "integration.duration=0.4",
    "metrics.window=0.2",
    "metrics.settle_time=0.2",
    "montecarlo.record_every=0.1",
    "montecarlo.truth.mass.amplitude={ kind = 'uniform', low = 0.1, high = 0.3 }",
    "montecarlo.initial.position={ kind = 'normal', mean = 0.0, std = 0.5 }",
    "montecarlo.initial.attitude_deg={ kind = 'uniform', low = 0.0, high = 30.0 }",
]
STUDY = ["--samples", "10", "--seed", "3", "--chunk-size", "4", "--x64"]  # three chunks, the last one padded


def _free_port() -> int:
    """A TCP port of 127.0.0.1 that nothing listens on now."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _start(out: Path, *args: str, env: dict | None = None) -> subprocess.Popen:
    """``jaxquad montecarlo`` of the study into ``out`` on the CPU, with the XLA flags of the tests
    (conftest) and the variables ``env``."""
    env = {**os.environ, "PYTHONPATH": str(ROOT), "JAX_PLATFORMS": "cpu", **(env or {})}
    sets = [item for override in SETS for item in ("--set", override)]
    command = [sys.executable, "-m", "jaxquad.app.cli", "montecarlo", *STUDY, *sets, "--out", str(out), *args]
    return subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _finish(runs: dict) -> dict:
    """``{name: (stdout, stderr)}`` of the started ``runs``; fails with every process's stderr unless
    all of them exit with 0 within ``TIMEOUT`` of now."""
    deadline = time.monotonic() + TIMEOUT
    outputs, failed = {}, []
    for name, proc in runs.items():
        try:
            outputs[name] = proc.communicate(timeout=max(deadline - time.monotonic(), 0.1))
        except subprocess.TimeoutExpired:
            proc.kill()
            outputs[name] = proc.communicate()
            failed.append(f"{name}: no exit within {TIMEOUT} s")
            continue
        if proc.returncode != 0:
            failed.append(f"{name}: exit status {proc.returncode}")
    if failed:
        report = "\n".join(f"--- {name}: stderr ---\n{err}" for name, (_, err) in outputs.items())
        pytest.fail("; ".join(failed) + "\n" + report)
    return outputs


def _own_lines(text: str) -> list:
    """The lines of ``text`` less those that gloo prints on stdout when the processes connect."""
    return [line for line in text.splitlines() if not line.startswith("[Gloo]")]


def _npz(path: Path) -> dict:
    """The arrays of an ``.npz`` file by name."""
    with np.load(path, allow_pickle=False) as data:
        return {name: data[name] for name in data.files}


def _same_arrays(a: dict, b: dict) -> None:
    """Bitwise equal arrays (NaN equal to NaN) under the same names."""
    assert sorted(a) == sorted(b)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def _pair(out: Path) -> dict:
    """``jaxquad montecarlo`` into ``out`` as processes 0 and 1 of 2, started side by side; the
    coordinator listens on 127.0.0.1 alone (JAX's default is every interface)."""
    address = f"127.0.0.1:{_free_port()}"
    pair = ["--coordinator", address, "--num-processes", "2"]
    env = {"JAX_COORDINATOR_BIND_ADDRESS": address}
    return {f"process {i} of 2": _start(out, *pair, "--process-id", str(i), env=env) for i in range(2)}


@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    """``(one, two, outputs)``: the study run by one process with two devices into ``one`` and by two
    processes into ``two``, all three at once, with each process's ``(stdout, stderr)``."""
    one, two = tmp_path_factory.mktemp("one"), tmp_path_factory.mktemp("two")
    return one, two, _finish({"one process, two devices": _start(one, "--devices", "2"), **_pair(two)})


def test_two_processes_give_the_study_of_one_process_with_two_devices(studies):
    one, two, outputs = studies
    _same_arrays(_npz(two / "samples.npz"), _npz(one / "samples.npz"))
    for chunk in sorted(p.name for p in (one / "chunks").iterdir()):
        _same_arrays(_npz(two / "chunks" / chunk), _npz(one / "chunks" / chunk))
    assert sorted(p.name for p in (two / "chunks").iterdir()) == [f"chunk_00000{i}.npz" for i in range(3)]
    for name in ("study.json", "summary.json", "samples.csv"):
        assert (two / name).read_bytes() == (one / name).read_bytes(), name
    assert json.loads((two / "summary.json").read_text())["samples"] == 10

    out0, err0 = outputs["process 0 of 2"]
    out1, err1 = outputs["process 1 of 2"]
    assert "2 device(s) (cpu), process 0 of 2" in err0 and "chunk 3/3  10/10 samples" in err0
    assert _own_lines(out0) == _own_lines(outputs["one process, two devices"][0])  # the same table
    assert "2 device(s) (cpu), process 1 of 2" in err1 and "chunk" not in err1 and _own_lines(out1) == []


def test_two_processes_resume_from_the_chunks_they_wrote(studies):
    _, two, _ = studies
    before = _npz(two / "samples.npz")
    outputs = _finish(_pair(two))
    err0 = outputs["process 0 of 2"][1]
    # A log shows the first and the last chunk (app.progress); none was simulated again.
    assert "chunk 1/3" in err0 and "chunk 3/3" in err0 and "compiled and ran" not in err0
    assert err0.count("(loaded from an earlier run)") == err0.count("chunk ") >= 2
    _same_arrays(_npz(two / "samples.npz"), before)


@pytest.mark.parametrize(
    "args, line",
    [
        (
            ("--coordinator", "127.0.0.1:1234"),
            "--coordinator, --num-processes and --process-id: expected all three or none",
        ),
        (
            ("--coordinator", "127.0.0.1", "--num-processes", "2", "--process-id", "0"),
            "--coordinator = '127.0.0.1': expected HOST:PORT with a port from 1 to 65535",
        ),
        (
            ("--coordinator", "h:1234", "--num-processes", "0", "--process-id", "0"),
            "--num-processes = 0: expected an integer >= 1",
        ),
        (
            ("--coordinator", "h:1234", "--num-processes", "2", "--process-id", "2"),
            "--process-id = 2: expected an integer from 0 to --num-processes - 1 = 1",
        ),
    ],
)
def test_bad_process_options_are_one_line_before_anything_starts(args, line, tmp_path, capsys):
    assert cli.main(["montecarlo", "--out", str(tmp_path / "out"), *args]) == 2
    assert [text for text in capsys.readouterr().err.splitlines() if text.strip()] == [
        f"jaxquad montecarlo: error: {line}"
    ]
    assert not (tmp_path / "out").exists()
