"""File-system faults, made for real: an output directory remounted read-only and a tmpfs that
fills up in the middle of a run, symbolic links that loop or point to nothing, and names and
paths longer than the system allows. Each ends in one line naming the path and what to do, never
an internal error with a log file; what was written before stays complete, and a study resumed
after the fault is bitwise the uninterrupted one."""

import errno
import json
import os
import shlex
import subprocess
import sys
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import SETS, _float64_after_each_command  # noqa: F401 (an autouse fixture)

from jaxquad.app import cli, run_dir, study_dir

STUDY = ["--x64", "--samples", "6", "--chunk-size", "2", *SETS]  # three chunks of two samples
SIMULATE = ["--x64", *SETS]


def _mount(*args) -> None:
    """``mount ARGS``; skips the test where this machine does not let it mount."""
    done = subprocess.run(["mount", *map(str, args)], capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f"mount {' '.join(map(str, args))} is not allowed here: {done.stderr.strip()}")


@contextmanager
def _tmpfs(where: Path, size: str):
    """A tmpfs of ``size`` mounted at ``where`` (made) for the block."""
    where.mkdir()
    _mount("-t", "tmpfs", "-o", f"size={size}", "tmpfs", where)
    try:
        yield where
    finally:
        subprocess.run(["umount", where], check=True)


@contextmanager
def _bound(source: Path, where: Path):
    """``source`` bind-mounted at ``where`` (made) for the block; ``_read_only(where)`` remounts it read-only."""
    where.mkdir()
    _mount("--bind", source, where)
    try:
        yield where
    finally:
        subprocess.run(["umount", where], check=True)


def _read_only(where: Path, read_only: bool = True) -> None:
    _mount("-o", f"remount,{'ro' if read_only else 'rw'},bind", where)


def _fill(mount: Path) -> None:
    """Write a file at the top of the tmpfs ``mount`` until the file system is full (ENOSPC)."""
    fd = os.open(mount / "filler", os.O_WRONLY | os.O_CREAT | os.O_APPEND)
    try:
        while True:
            os.write(fd, b"\0" * 65536)
    except OSError as err:
        assert err.errno == errno.ENOSPC
    finally:
        os.close(fd)


def _main(capsys, *args) -> tuple:
    """``(exit code, the non-empty stderr lines)`` of ``jaxquad ARGS`` run in this process."""
    capsys.readouterr()
    code = cli.main([str(a) for a in args])
    return code, [line for line in capsys.readouterr().err.splitlines() if line.strip()]


def _after_first_chunk(monkeypatch, fault) -> None:
    """Call ``fault()`` once the study has written its first chunk file."""
    save = study_dir.ChunkFiles.save

    def saving(self, chunk, columns):
        save(self, chunk, columns)
        if chunk == 0:
            fault()

    monkeypatch.setattr(study_dir.ChunkFiles, "save", saving)


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    """The study run without a fault."""
    folder = tmp_path_factory.mktemp("whole") / "study"
    assert cli.main(["montecarlo", *STUDY, "--out", str(folder)]) == 0
    return folder


def _npz(path: Path) -> dict:
    with np.load(path, allow_pickle=False) as data:
        return {name: data[name] for name in data.files}


def _stopped_after_the_first_chunk(folder: Path, lines: list, reason: str, remedy: str) -> None:
    """The study in ``folder`` stopped on its second chunk file with the one line of ``reason``; its
    first chunk is complete, nothing else of it is there and it is not marked finished."""
    again = "jaxquad montecarlo " + shlex.join([*STUDY, "--out", str(folder)])
    chunk = folder / "chunks" / "chunk_000001.npz"
    assert lines[-1] == (
        f"jaxquad montecarlo: cannot write '{chunk}': {reason}; {remedy}; stopped after chunk 1 of 3; "
        f"resume with: {again}"
    )
    assert not any("Traceback" in line or "internal error" in line for line in lines)
    assert sorted(p.name for p in (folder / "chunks").iterdir()) == ["chunk_000000.npz"]
    assert sorted(p.name for p in folder.iterdir()) == ["chunks", "run.json", "study.json"]
    assert json.loads((folder / "run.json").read_text())["complete"] is False


def _resumed_to(folder: Path, whole: Path, capsys) -> None:
    """Resumed, the study in ``folder`` keeps its first chunk file (loaded, not written again) and ends
    bitwise the uninterrupted one."""
    first = folder / "chunks" / "chunk_000000.npz"
    kept = (first.stat().st_ino, first.stat().st_mtime_ns)
    code, lines = _main(capsys, "montecarlo", *STUDY, "--out", folder)
    assert code == 0, lines
    assert (first.stat().st_ino, first.stat().st_mtime_ns) == kept
    for name in ("summary.json", "samples.csv"):
        assert (folder / name).read_bytes() == (whole / name).read_bytes(), name
    got, expected = _npz(folder / "samples.npz"), _npz(whole / "samples.npz")
    assert sorted(got) == sorted(expected)
    for name in expected:
        np.testing.assert_array_equal(got[name], expected[name], err_msg=name)


def test_a_study_on_a_full_disk_stops_in_one_line_and_resumes_bitwise_once_there_is_room(
    whole, tmp_path, capsys, monkeypatch, no_log
):
    with _tmpfs(tmp_path / "disk", "1m") as disk:
        folder = disk / "study"
        _after_first_chunk(monkeypatch, lambda: _fill(disk))
        code, lines = _main(capsys, "montecarlo", *STUDY, "--out", folder)
        assert code == 1
        _stopped_after_the_first_chunk(folder, lines, "No space left on device", "free space on its file system")
        monkeypatch.undo()
        _mount("-o", "remount,size=4m", disk)  # room again, the filler still there
        _resumed_to(folder, whole, capsys)


def test_a_study_whose_directory_turns_read_only_stops_in_one_line_keeping_its_first_chunk(
    tmp_path, capsys, monkeypatch, no_log
):
    (tmp_path / "source").mkdir()
    with _bound(tmp_path / "source", tmp_path / "bound") as bound:
        folder = bound / "study"
        _after_first_chunk(monkeypatch, lambda: _read_only(bound))
        code, lines = _main(capsys, "montecarlo", *STUDY, "--out", folder)
        assert code == 1
        remedy = "make its file system writable (it is mounted read-only)"
        _stopped_after_the_first_chunk(folder, lines, "Read-only file system", remedy)
        store = study_dir.ChunkFiles(
            folder, json.loads((folder / "study.json").read_text())["fingerprint"], False, 6, 2
        )
        assert store.load(0) is not None and capsys.readouterr().err == ""  # complete, as a resumed run reads it


def test_a_simulation_on_a_full_disk_stops_in_one_line_and_runs_again_once_there_is_room(
    tmp_path, capsys, monkeypatch, no_log
):
    prepare = run_dir.prepare

    def prepared_then_full(*args, **kwargs):
        continued = prepare(*args, **kwargs)
        _fill(disk)
        return continued

    with _tmpfs(tmp_path / "disk", "1m") as disk:
        folder = disk / "sim"
        monkeypatch.setattr(run_dir, "prepare", prepared_then_full)
        code, lines = _main(capsys, "simulate", *SIMULATE, "--out", folder)
        assert code == 1
        assert lines[-1] == (
            f"jaxquad simulate: cannot write '{folder / 'summary.json'}': No space left on device; "
            "free space on its file system, then run the command again"
        )
        assert not any("Traceback" in line for line in lines)
        assert sorted(p.name for p in folder.iterdir()) == ["run.json"]  # no partial or temporary file
        assert json.loads((folder / "run.json").read_text())["complete"] is False
        monkeypatch.undo()
        (disk / "filler").unlink()
        code, lines = _main(capsys, "simulate", *SIMULATE, "--out", folder)
        assert code == 0, lines
        assert sorted(p.name for p in folder.iterdir()) == ["run.json", "summary.json", "trajectory.npz"]
        assert json.loads((folder / "run.json").read_text())["complete"] is True


def test_a_full_disk_before_the_first_file_is_one_line_before_compiling(tmp_path, capsys, no_log):
    with _tmpfs(tmp_path / "disk", "64k") as disk:
        _fill(disk)
        folder = disk / "sim"
        code, lines = _main(capsys, "simulate", *SIMULATE, "--out", folder)
        assert (code, lines) == (
            1,
            [
                f"jaxquad simulate: cannot write '{folder / 'run.json'}': No space left on device; "
                "free space on its file system, then run the command again"
            ],
        )
        assert list(folder.iterdir()) == []


@pytest.mark.parametrize("command", ["simulate", "montecarlo", "tune", "compare"])
def test_a_read_only_output_directory_is_refused_before_anything_is_written(tmp_path, capsys, command, no_log):
    (tmp_path / "source").mkdir()
    with _bound(tmp_path / "source", tmp_path / "bound") as bound:
        _read_only(bound)
        code, lines = _main(capsys, command, "--out", bound / "run")
        assert (code, lines) == (
            2,
            [
                f"jaxquad {command}: error: --out = '{bound / 'run'}': cannot write in '{bound}' "
                "(Read-only file system); choose another --out"
            ],
        )
    assert list((tmp_path / "source").iterdir()) == []


# Paths that cannot name a directory --------------------------------------------------------------


@pytest.fixture
def links(tmp_path):
    """``tmp_path`` with a link to itself (``loop``), two links to each other (``a``, ``b``) and a
    link to nothing (``dangling``)."""
    (tmp_path / "loop").symlink_to("loop")
    (tmp_path / "a").symlink_to("b")
    (tmp_path / "b").symlink_to("a")
    (tmp_path / "dangling").symlink_to("nowhere")
    return tmp_path


LOOP = "is a symbolic link loop (Too many levels of symbolic links); remove the link or choose another --out"
MISSING = "is a symbolic link to a missing target (No such file or directory); remove the link or choose another --out"


@pytest.mark.parametrize(
    "out, line",
    [
        ("loop", f"--out = '{{out}}': {LOOP}"),
        ("a", f"--out = '{{out}}': {LOOP}"),
        ("loop/study", f"--out = '{{out}}': '{{root}}/loop' on its way {LOOP}"),
        ("dangling", f"--out = '{{out}}': {MISSING}"),
        ("dangling/study", f"--out = '{{out}}': '{{root}}/dangling' on its way {MISSING}"),
    ],
)
@pytest.mark.parametrize("command", ["simulate", "montecarlo", "tune", "compare"])
def test_an_output_path_through_a_looping_or_dangling_link_is_one_line(links, capsys, command, out, line, no_log):
    before = sorted(os.listdir(links))
    code, lines = _main(capsys, command, "--out", links / out)
    assert (code, lines) == (2, [f"jaxquad {command}: error: " + line.format(out=links / out, root=links)])
    assert (
        sorted(os.listdir(links)) == before and (links / "dangling").is_symlink() and not (links / "nowhere").exists()
    )


def test_a_name_or_a_path_too_long_is_one_line_with_an_excerpt_of_it(tmp_path, capsys, no_log):
    long_name = tmp_path / ("n" * 256)
    code, lines = _main(capsys, "montecarlo", "--out", long_name)
    shown = f"{str(long_name)[:40]}...({len(str(long_name)) - 70} characters)...{'n' * 30}"
    assert (code, lines) == (
        2,
        [
            f"jaxquad montecarlo: error: --out = '{shown}': holds a name of 256 bytes, longer than the 255 a file "
            "name may have; choose another --out"
        ],
    )
    deep = tmp_path.joinpath(*["d" * 250] * 17)  # each name allowed, the whole path not
    size = len(os.fsencode(str(deep)))
    code, lines = _main(capsys, "simulate", "--out", deep)
    assert code == 2 and len(lines) == 1 and len(lines[0]) < 300
    assert lines[0].endswith(
        f"is {size} bytes long as an absolute path, longer than the 4031 that leave room for the files in it; "
        "choose a shorter --out"
    )
    assert list(tmp_path.iterdir()) == [tmp_path / "logs"]


def test_path_faults_are_refused_before_jax_is_imported(links):
    outs = [("montecarlo", links / "loop"), ("montecarlo", links / "dangling" / "x"), ("simulate", links / ("n" * 300))]
    calls = ", ".join(f"cli.main([{command!r}, '--out', {str(out)!r}])" for command, out in outs)
    program = f"import sys; from jaxquad.app import cli; print([{calls}], 'jax' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", program], capture_output=True, text=True, timeout=120)
    assert done.stdout.split("\n")[0] == "[2, 2, 2] False", done.stderr
    assert len(done.stderr.strip().splitlines()) == 3


def test_a_config_through_a_looping_link_named_like_a_library_scenario_is_not_read_as_that_scenario(
    links, capsys, monkeypatch, no_log
):
    (links / "paper").symlink_to("paper")  # a file the user names, not the built-in 'paper' scenario
    monkeypatch.chdir(links)
    before = sorted(os.listdir(links))
    code, lines = _main(capsys, "simulate", "--config", "paper", "--out", links / "sim")
    assert (code, lines) == (
        2,
        [
            "jaxquad simulate: error: --config = 'paper': cannot be read (Too many levels of symbolic links); "
            "expected a readable TOML file"
        ],
    )
    assert sorted(os.listdir(links)) == before
