"""A tuning run killed (SIGKILL) during its final writes resumes to the gains of an uninterrupted run."""

import json
import signal
import subprocess
import sys

import pytest
from cli_helpers import TUNING, tune_process, tuned

# jaxquad ARGV[2:] in a new process that kills itself (SIGKILL) at the N-th atomic rename
# (jaxquad.app.io) of the file NAME, ARGV[1] = "NAME:N": the file's new content is written to a
# temporary file, which is never renamed.
KILLED_AT_RENAME = """
import os, signal, sys
from pathlib import Path

rename = os.replace
name, _, nth = sys.argv[1].partition(":")
renames = []


def replace(src, dst, *args, **kwargs):
    if Path(dst).name == name:
        renames.append(dst)
        if len(renames) == int(nth):
            os.kill(os.getpid(), signal.SIGKILL)
    return rename(src, dst, *args, **kwargs)


os.replace = replace
from jaxquad.app import cli

sys.exit(cli.main(sys.argv[2:]))
"""


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    """The folder of an uninterrupted tuning run."""
    folder = tmp_path_factory.mktemp("whole") / "tuned"
    err = tune_process(folder).communicate(timeout=900)[1]
    assert "Traceback" not in err
    return folder


@pytest.mark.slow  # about 2.5 minutes: five short tuning runs, each compiling its gradient
# The gains, and the mark of a finished run (its second write, the run's last; the first marks the start).
@pytest.mark.parametrize("written", ["gains.toml:1", "run.json:2"])
def test_tuning_killed_during_its_final_write_resumes_to_the_uninterrupted_gains(tmp_path, whole, written):
    folder = tmp_path / "tuned"
    killed = subprocess.run(
        [sys.executable, "-c", KILLED_AT_RENAME, written, "tune", *TUNING, "--out", str(folder)],
        capture_output=True,
        text=True,
        timeout=900,
    )
    assert killed.returncode == -signal.SIGKILL, killed.stderr
    assert json.loads((folder / "run.json").read_text())["complete"] is False
    assert any(".tmp" in path.name for path in folder.iterdir())  # the write it was killed in

    resumed = tune_process(folder, "--resume")
    err = resumed.communicate(timeout=900)[1]
    assert resumed.returncode == 0 and "Traceback" not in err, err
    assert tuned(folder) == tuned(whole)
    assert json.loads((folder / "run.json").read_text())["complete"] is True
    assert not [path.name for path in folder.rglob("*") if ".tmp" in path.name]  # the orphan is gone
