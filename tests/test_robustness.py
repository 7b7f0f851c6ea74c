"""Careless and hostile input to every command: one line and a non-zero exit, never a traceback;
output directories that are checked before compiling and never mix two runs; chunks of a study
that are verified on resume."""

import json
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import jax
import numpy as np
import pytest
from cli_helpers import SETS, SHORT, TUNING, _float64_after_each_command, tune_process, tuned  # noqa: F401 (an autouse fixture)

from jaxquad import __version__
from jaxquad.app import cli, run_dir, study_dir
from jaxquad.config import identity, scenario

STUDY = ["--x64", "--samples", "6", "--chunk-size", "2", *SETS]  # three chunks of two samples


def _main(capsys, *args) -> tuple:
    """``(exit code, the non-empty stderr lines, seconds)`` of ``jaxquad ARGS`` run in this process."""
    capsys.readouterr()
    tic = time.perf_counter()
    code = cli.main([str(a) for a in args])
    seconds = time.perf_counter() - tic
    return code, [line for line in capsys.readouterr().err.splitlines() if line.strip()], seconds


LOCATION_SECONDS = 3.0  # an output location is refused within this
# Other bad input is refused before compiling: well within this, while compiling the shortest rollout
# takes over 20 s on the 2-core machine (building and tracing a scenario takes a few seconds under load).
BEFORE_COMPILING_SECONDS = 10.0


def _refused(capsys, line: str, *args, within: float = LOCATION_SECONDS) -> None:
    """The command exits with 2 and prints only ``jaxquad COMMAND: error: LINE``, in under ``within`` s."""
    code, lines, seconds = _main(capsys, *args)
    assert (code, lines) == (2, [f"jaxquad {args[0]}: error: {line}"])
    assert seconds < within


@pytest.fixture
def files(tmp_path):
    """Files that are not scenarios: a directory, a binary file and a Latin-1 text file."""
    (tmp_path / "folder").mkdir()
    (tmp_path / "binary.toml").write_bytes(b"\x00\x01\xff\xfe")
    (tmp_path / "latin1.toml").write_bytes('name = "Zürich"\n'.encode("latin-1"))
    (tmp_path / "compare3.toml").write_text("compare = 3\n")
    return tmp_path


@pytest.mark.parametrize(
    "args, line",
    [
        (["simulate", "--config", "folder"], "--config = '{}/folder': is a directory; expected a TOML file"),
        (
            ["simulate", "--config", "binary.toml"],
            "--config = '{}/binary.toml': not UTF-8 text; expected a TOML file (UTF-8)",
        ),
        (
            ["montecarlo", "--config", "latin1.toml"],
            "--config = '{}/latin1.toml': not UTF-8 text; expected a TOML file (UTF-8)",
        ),
        (["simulate", "--gains", "folder"], "--gains = '{}/folder': is a directory; expected a TOML file"),
        (["compare", "--scenarios", "folder"], "--scenarios = '{}/folder': is a directory; expected a TOML file"),
        (["compare", "--config", "compare3.toml"], "compare = 3 (in --config '{}/compare3.toml'): expected a table"),
        (["compare", "--samples", "0"], "--samples = 0: expected an integer >= 1"),
    ],
)
def test_a_file_that_is_no_scenario_is_named_as_the_user_gave_it(files, capsys, args, line):
    args = [str(files / a) if a.endswith((".toml", "folder")) else a for a in args]
    _refused(capsys, line.format(files), *args, "--out", files / "out", within=BEFORE_COMPILING_SECONDS)
    assert not (files / "out").exists()


@pytest.mark.parametrize(
    "command, override, line",
    [
        ("simulate", "truth.mass=3", "truth.mass = 3: expected a table"),
        ("tune", "tune.train=3", "tune.train = 3: expected a table"),
        ("montecarlo", "montecarlo.truth=4", "montecarlo.truth = 4: expected a table"),
        ("simulate", "=3", "--set '=3': the key '' is empty or has an empty part; expected section.key=value"),
        (
            "simulate",
            "vehicle..mass=1",
            "--set 'vehicle..mass=1': the key 'vehicle..mass' is empty or has an empty "
            "part; expected section.key=value",
        ),
        (
            "montecarlo",
            "montecarlo.seed=18446744073709551616",
            "montecarlo.seed = 18446744073709551616: expected an integer >= 0 and <= 4294967295",
        ),
        ("tune", "tune.bounds.mu1=[50.0, 1.0]", "tune.bounds.mu1 = [50.0, 1.0]: expected 0 <= low < high"),
    ],
)
def test_bad_values_are_one_line_naming_the_key_as_typed(tmp_path, capsys, command, override, line):
    _refused(capsys, line, command, "--set", override, "--out", tmp_path / "out", within=BEFORE_COMPILING_SECONDS)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "override, line",
    [
        (
            "vehicle.mass=1e-300",
            "vehicle.mass = 1e-300: underflows to 0 or loses its digits (the smallest normal is 1.18e-38) in "
            "float32; run in float64 (--x64)",
        ),
        (
            "controller.attitude.mu1=1e39",
            "controller.attitude.mu1 = 1e+39: overflows (the largest is 3.4e+38) in float32; run in float64 (--x64)",
        ),
        (
            "initial.quaternion=[1e30, 1e30, 0.0, 0.0]",
            "initial.quaternion = [1e+30, 1e+30, 0.0, 0.0]: its norm overflows in float32; run in float64 (--x64)",
        ),
    ],
)
def test_a_value_float32_cannot_hold_is_refused_in_a_float32_run_and_not_in_float64(tmp_path, capsys, override, line):
    _refused(capsys, line, "simulate", "--set", override, "--out", tmp_path / "out", within=BEFORE_COMPILING_SECONDS)
    doc = scenario.load(overrides=[override])
    with jax.enable_x64(True):  # the float32 command above turned x64 off for the process
        built, default = (scenario.build(d, jax.numpy.float64) for d in (doc, scenario.load()))
    # float64 holds it: every float is a float64, finite wherever the default scenario's is (its
    # motor limits are infinite: none)
    for leaf, reference in zip(jax.tree.leaves(built), jax.tree.leaves(default), strict=True):
        leaf, reference = np.asarray(leaf), np.asarray(reference)
        if np.issubdtype(leaf.dtype, np.floating):
            assert leaf.dtype == np.float64
            np.testing.assert_array_equal(np.isfinite(leaf), np.isfinite(reference))
    # The failed start leaves nothing that blocks the corrected run in the same directory.
    assert run_dir.prepare(tmp_path / "out", "--out", "simulate", {"dtype": "float32"}) is False


def _study_json(tmp_path, text: str):
    folder = tmp_path / "study"
    folder.mkdir()
    (folder / "study.json").write_text(text)
    return folder


@pytest.mark.parametrize(
    "text, problem",
    [
        ("{ not json", "its study.json is corrupt (not a study record); delete the directory or choose another one"),
        ("[1, 2]", "its study.json is corrupt (not a study record); delete the directory or choose another one"),
        (
            json.dumps({"jaxquad_version": "0.0.1", "samples": 4}),
            f"holds a study of jaxquad 0.0.1 (this is {__version__}); rerun it into another directory",
        ),
    ],
)
def test_a_corrupt_or_foreign_study_json_is_one_line(tmp_path, capsys, text, problem):
    folder = _study_json(tmp_path, text)
    _refused(capsys, f"--study = '{folder}': {problem}", "simulate", "--study", folder, "--sample", "0")
    assert sorted(p.name for p in folder.iterdir()) == ["study.json"]


def test_an_unforeseen_exception_is_one_line_with_the_log_of_its_traceback(monkeypatch, capsys):
    def broken(args):
        raise RuntimeError("something\nno check foresaw")

    parser = cli.build_parser()
    monkeypatch.setattr(cli, "build_parser", lambda: _with_handler(parser, broken))
    code, lines, _ = _main(capsys, "simulate")
    assert code == 1 and len(lines) == 1
    prefix = "jaxquad simulate: internal error: RuntimeError: something no check foresaw; traceback written to "
    assert lines[0].startswith(prefix)
    log = Path(lines[0][len(prefix) :])
    assert "Traceback" in log.read_text() and "in broken" in log.read_text()
    log.unlink()


def test_an_interrupt_is_one_line_and_exit_130(monkeypatch, capsys):
    def interrupted(args):
        raise KeyboardInterrupt

    parser = cli.build_parser()
    monkeypatch.setattr(cli, "build_parser", lambda: _with_handler(parser, interrupted))
    code, lines, _ = _main(capsys, "compare")
    assert (code, lines) == (130, ["jaxquad compare: interrupted"])


def _with_handler(parser, handler):
    """``parser`` whose every command runs ``handler``."""
    for action in parser._subparsers._group_actions:
        for sub in action.choices.values():
            sub.set_defaults(handler=handler)
    return parser


# Output locations ------------------------------------------------------------------------------


def _settings(*overrides, dtype="float32"):
    return identity.settings(scenario.load(overrides=list(overrides)), dtype=dtype)


def _earlier_run(folder, command="simulate", settings=None, complete=True, files=("summary.json",)):
    """A directory holding an earlier run of ``command``."""
    run_dir.prepare(folder, "--out", command, settings or _settings(*SHORT))
    for name in files:
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text("earlier")
    if complete:
        run_dir.finished(folder)
    return folder


@pytest.mark.parametrize("command", ["simulate", "montecarlo", "tune", "compare"])
def test_every_command_refuses_a_file_or_an_unwritable_place_before_compiling(tmp_path, capsys, command):
    extra = ["--set", "tune.bounds.mu1=[1.0, 50.0]"] if command == "tune" else []
    sets = [] if command == "compare" else SETS
    (tmp_path / "file").write_text("mine")
    _refused(
        capsys,
        f"--out = '{tmp_path}/file': is a file, not a directory; choose another --out",
        command,
        *sets,
        *extra,
        "--out",
        tmp_path / "file",
    )
    _refused(
        capsys,
        f"--out = '{tmp_path}/file/run': '{tmp_path}/file' is a file, not a directory; choose another --out",
        command,
        *sets,
        *extra,
        "--out",
        tmp_path / "file" / "run",
    )
    _refused(
        capsys,
        "--out = '/proc/jaxquad/run': cannot write in '/proc' (No such file or directory); choose another --out",
        command,
        *sets,
        *extra,
        "--out",
        "/proc/jaxquad/run",
    )
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "notes.txt").write_text("mine")
    _refused(
        capsys,
        f"--out = '{tmp_path}/mine': holds files of no jaxquad run (no run.json); choose another --out or empty it",
        command,
        *sets,
        *extra,
        "--out",
        tmp_path / "mine",
        "--overwrite",
    )
    assert (tmp_path / "file").read_text() == "mine" and (tmp_path / "mine" / "notes.txt").read_text() == "mine"


def test_a_directory_of_another_command_is_refused_even_with_overwrite(tmp_path, capsys):
    folder = _earlier_run(tmp_path / "run", command="montecarlo", files=("chunks/chunk_000000.npz",))
    _refused(
        capsys,
        f"--out = '{folder}': holds a `jaxquad montecarlo` run, not a simulate one; choose another --out",
        "simulate",
        *SETS,
        "--out",
        folder,
        "--overwrite",
    )
    assert (folder / "chunks" / "chunk_000000.npz").read_text() == "earlier"


def test_an_earlier_run_is_refused_naming_the_keys_that_differ_or_that_it_is_the_same(tmp_path, capsys):
    folder = _earlier_run(tmp_path / "run")
    _refused(
        capsys,
        f"--out = '{folder}': holds a simulate run of other settings (controller.attitude.mu1: "
        "10.0 -> 5, integration.duration: 0.5 -> 1); pass --overwrite to replace it or choose another --out",
        "simulate",
        *SETS,
        "--set",
        "integration.duration=1",
        "--set",
        "controller.attitude.mu1=5",
        "--out",
        folder,
    )
    _refused(
        capsys,
        f"--out = '{folder}': holds an earlier simulate run of the same settings; pass --overwrite to "
        "replace it or choose another --out",
        "simulate",
        *SETS,
        "--out",
        folder,
    )
    assert (folder / "summary.json").read_text() == "earlier"


def test_overwrite_removes_every_file_of_the_earlier_run_and_orphans_go(tmp_path):
    folder = _earlier_run(tmp_path / "run", files=("summary.json", "errors.png", "sample_3/summary.json"))
    (folder / ".trajectory.npz.a1b2c3.tmp").write_text("killed during a write")
    assert run_dir.prepare(folder, "--out", "simulate", _settings(), overwrite=True) is False
    assert sorted(p.name for p in folder.iterdir()) == ["run.json"]
    marker = json.loads((folder / "run.json").read_text())
    assert marker == {"command": "simulate", "jaxquad_version": __version__, "settings": _settings(), "complete": False}


def test_a_directory_holding_only_another_processs_temporary_file_is_empty(tmp_path):
    """Processes started side by side on one --out (a distributed study) each probe it for writing: one
    may see the other's probe file, which is no earlier run."""
    folder = tmp_path / "run"
    folder.mkdir()
    (folder / ".jaxquad-probe.a1b2c3.tmp").write_text("")
    assert run_dir.prepare(folder, "--out", "simulate", _settings()) is False
    (folder / "notes.txt").write_text("mine")
    (folder / "run.json").unlink()
    with pytest.raises(run_dir.RunDirError, match="holds files of no jaxquad run"):
        run_dir.prepare(folder, "--out", "simulate", _settings())


def test_an_unfinished_run_without_results_does_not_block_a_changed_rerun(tmp_path):
    folder = _earlier_run(tmp_path / "run", command="montecarlo", complete=False, files=("study.json",))
    study = {"resume": True, "progress": ("chunks",)}
    assert run_dir.prepare(folder, "--out", "montecarlo", _settings("montecarlo.seed=4"), **study) is False
    assert sorted(p.name for p in folder.iterdir()) == ["run.json"]
    # With chunks it holds results: a changed rerun is refused, the same one continues.
    _earlier_run(folder, command="montecarlo", complete=False, files=("chunks/chunk_000000.npz",))
    with pytest.raises(run_dir.RunDirError, match=r"holds a montecarlo run of other settings \(montecarlo.seed"):
        run_dir.prepare(folder, "--out", "montecarlo", _settings(*SHORT, "montecarlo.seed=4"), **study)
    assert run_dir.prepare(folder, "--out", "montecarlo", _settings(*SHORT), **study) is True
    assert (folder / "chunks" / "chunk_000000.npz").is_file()


def test_a_run_of_another_version_or_with_a_corrupt_run_json_is_refused(tmp_path, capsys):
    folder = _earlier_run(tmp_path / "run")
    marker = json.loads((folder / "run.json").read_text())
    (folder / "run.json").write_text(json.dumps({**marker, "jaxquad_version": "0.0.1"}))
    _refused(
        capsys,
        f"--out = '{folder}': holds a simulate run of jaxquad 0.0.1 (this is {__version__}); pass "
        "--overwrite to replace it or choose another --out",
        "simulate",
        *SETS,
        "--out",
        folder,
    )
    (folder / "run.json").write_bytes(b"\xff{")
    _refused(
        capsys,
        f"--out = '{folder}': its run.json cannot be read; pass --overwrite to replace the run or choose another --out",
        "simulate",
        *SETS,
        "--out",
        folder,
    )


def test_tune_into_a_checkpoint_needs_resume_or_overwrite_and_resume_needs_the_same_setup(tmp_path, capsys):
    bounds = "tune.bounds.mu1=[1.0, 50.0]"
    folder = _earlier_run(
        tmp_path / "tuned", "tune", _settings(*SHORT, bounds), complete=False, files=("checkpoint.npz",)
    )
    _refused(
        capsys,
        f"--out = '{folder}': holds an earlier tune run of the same settings; pass --resume to continue "
        "it or --overwrite to start again or choose another --out",
        "tune",
        *SETS,
        "--set",
        bounds,
        "--out",
        folder,
    )
    _refused(
        capsys,
        f"--out = '{folder}': holds a tune run of other settings (tune.bounds.mu1: [1.0, 50.0] -> "
        "[1.0, 40.0]); pass --overwrite to replace it or choose another --out",
        "tune",
        *SETS,
        "--set",
        "tune.bounds.mu1=[1.0, 40.0]",
        "--out",
        folder,
        "--resume",
    )
    assert (folder / "checkpoint.npz").read_text() == "earlier"


def test_a_checkpoint_of_another_tuning_setup_is_refused_naming_the_key(tmp_path, paper_setup):
    from jaxquad.app import tune_study
    from jaxquad.config import tune_plan as tune_config
    from jaxquad.studies import tuning as tune

    doc = scenario.load(overrides=[*SHORT, "tune.bounds.mu1=[1.0, 50.0]"])
    state = tune.LoopState(*[np.zeros(()) for _ in tune.LoopState._fields])
    tune_study.NpzCheckpoints(tmp_path / "c.npz", tune_config.plan(doc, np.float64).identity).save(
        tune.Checkpoint(3, state, [])
    )
    changed = tune_study.NpzCheckpoints(tmp_path / "c.npz", tune_config.plan(doc, np.float32).identity)
    with pytest.raises(
        tune.TuneError, match=r"c.npz: a checkpoint of another tuning set-up \(dtype: 'float64' -> 'float32'\)"
    ):
        changed.load(state)


# Monte Carlo chunks ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def whole(tmp_path_factory):
    """An uninterrupted study of three chunks, through the command."""
    out = tmp_path_factory.mktemp("whole")
    assert cli.main(["montecarlo", *STUDY, "--out", str(out)]) == 0
    jax.config.update("jax_enable_x64", True)
    return out


def _columns(folder) -> dict:
    with np.load(folder / "samples.npz") as data:
        return {name: data[name] for name in data.files}


def test_a_rerun_recomputes_truncated_corrupt_misplaced_and_foreign_chunks_and_equals_the_whole_study(
    whole, tmp_path, capsys
):
    folder = tmp_path / "resumed"
    shutil.copytree(whole, folder)
    chunks = folder / "chunks"
    shutil.copy(chunks / "chunk_000000.npz", chunks / "chunk_000001.npz")  # another chunk's file
    data = (chunks / "chunk_000002.npz").read_bytes()
    (chunks / "chunk_000002.npz").write_bytes(data[: len(data) // 2])  # truncated
    for name in ("summary.json", "samples.npz", "samples.csv"):
        (folder / name).unlink()
    (folder / ".samples.npz.x1y2z3.tmp").write_text("killed during the final write")
    code, lines, _ = _main(capsys, "montecarlo", *STUDY, "--out", folder)
    assert code == 0
    assert f"  {chunks}/chunk_000001.npz: holds the samples of chunk 0, not of chunk 1; recomputing it" in lines
    assert f"  {chunks}/chunk_000002.npz: truncated or corrupt (not a chunk file); recomputing it" in lines
    assert "  chunk 1/3  2/6 samples  (loaded from an earlier run)" in lines
    assert not list(folder.rglob("*.tmp"))
    for name in ("summary.json", "samples.csv"):
        assert (folder / name).read_bytes() == (whole / name).read_bytes()
    resumed, expected = _columns(folder), _columns(whole)
    assert sorted(resumed) == sorted(expected)
    for name in expected:
        np.testing.assert_array_equal(resumed[name], expected[name], err_msg=name)

    # A chunk whose numbers were changed fails its checksum; one of another study its fingerprint.
    with np.load(chunks / "chunk_000001.npz") as stored:
        arrays = {name: stored[name] for name in stored.files}
    np.savez(chunks / "chunk_000001.npz", **{**arrays, "pos_rms": arrays["pos_rms"] * 2.0})
    np.savez(chunks / "chunk_000002.npz", **{**arrays, "fingerprint": np.asarray("0" * 64), "chunk": np.asarray("2")})
    code, lines, _ = _main(capsys, "montecarlo", *STUDY, "--out", folder)
    assert code == 0
    assert f"  {chunks}/chunk_000001.npz: corrupt (its contents do not match its checksum); recomputing it" in lines
    assert any(
        line.startswith(f"  {chunks}/chunk_000002.npz: from another study (fingerprint 000000000000, not ")
        for line in lines
    )
    for name in ("summary.json", "samples.csv"):
        assert (folder / name).read_bytes() == (whole / name).read_bytes()


def test_a_study_rerun_with_another_setting_is_refused_naming_it(whole, tmp_path, capsys):
    folder = tmp_path / "changed"
    shutil.copytree(whole, folder)
    _refused(
        capsys,
        f"--out = '{folder}': holds a montecarlo run of other settings (montecarlo.samples: 6 -> 8); "
        "pass --overwrite to replace it or choose another --out",
        "montecarlo",
        *STUDY,
        "--samples",
        "8",
        "--out",
        folder,
    )
    assert len(list((folder / "chunks").iterdir())) == 3


def test_results_that_would_not_fit_in_memory_are_refused_before_compiling(tmp_path, capsys, monkeypatch):
    from jaxquad.app import memory

    monkeypatch.setattr(memory, "machine_bytes", lambda: 16 * 10**9)
    long_run = ["--set", "integration.duration=100000", "--set", "metrics.window=1", "--out", tmp_path / "sim"]
    _refused(
        capsys,
        "the logged trajectory (100000000 records) would take about 18 GB, more than half of this machine's 16 GB "
        "of memory; raise output.log_every (now 1) or shorten integration.duration",
        "simulate",
        *long_run,
        within=BEFORE_COMPILING_SECONDS,
    )
    _refused(
        capsys,
        "the error series of the study (10000000 samples x 2001 records) would take about 320 GB, more than half of "
        "this machine's 16 GB of memory; use fewer --samples, a larger montecarlo.record_every (now 0.5) or "
        "a shorter integration.duration",  # the sample count as the user gave it
        "montecarlo",
        "--samples",
        "10000000",
        "--x64",
        "--set",
        "integration.duration=1000",
        "--out",
        tmp_path / "mc",
        within=BEFORE_COMPILING_SECONDS,
    )
    # The failed starts leave nothing that blocks the corrected runs.
    for command in ("simulate", "montecarlo"):
        folder = tmp_path / ("sim" if command == "simulate" else "mc")
        assert run_dir.prepare(folder, "--out", command, _settings(*SHORT), progress=("chunks",)) is False


# What a diverged or short run shows ------------------------------------------------------------


def test_a_diverged_short_run_says_when_and_shows_n_a_for_what_it_cannot_give(tmp_path, capsys):
    folder = tmp_path / "sim"
    short = [*SHORT, "metrics.settle_time=1", "divergence.max_speed=3"]  # settling after the end; fast is diverged
    code = cli.main(["simulate", "--x64", *[a for o in short for a in ("--set", o)], "--out", str(folder)])
    out, err = capsys.readouterr()
    assert code == 0
    summary = json.loads((folder / "summary.json").read_text())
    metrics = summary["metrics"]
    assert metrics["diverged"] is True and 0.0 < metrics["diverge_time"] < 0.5
    assert f"  diverged at t = {metrics['diverge_time']:.3f} s" in err.splitlines()
    assert metrics["pos_err_max_settled"] == "n/a"
    assert any(line.split() == ["pos_err_max_settled", "n/a", "m"] for line in out.splitlines())
    assert not any(word in out for word in ("nan", "None", "inf"))
    assert None not in metrics.values() and "NaN" not in json.dumps(metrics)
    assert json.loads((folder / "run.json").read_text())["complete"] is True
    assert sorted(p.name for p in folder.iterdir()) == ["run.json", "summary.json", "trajectory.npz"]


# Signals -----------------------------------------------------------------------------------------

# Ctrl-C stops a command in about a second; a compile beside it on the 2-core machine may slow that.
STOP_SECONDS = 5.0
SIGNALLED = ["--x64", "--samples", "400", "--chunk-size", "2", *SETS]  # 200 short chunks: time to interrupt


def _start(folder, args=SIGNALLED):
    return subprocess.Popen(
        [sys.executable, "-m", "jaxquad.app.cli", "montecarlo", *args, "--out", str(folder)],
        stderr=subprocess.PIPE,
        text=True,
    )


def _after_chunks(proc, folder, count: int) -> None:
    """Wait until the study in ``folder`` has written ``count`` chunks."""
    last = folder / "chunks" / f"chunk_{count - 1:06d}.npz"
    deadline = time.monotonic() + 600
    while not last.exists():
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
        time.sleep(0.02)


@pytest.mark.slow
def test_a_study_interrupted_by_sigint_then_killed_resumes_to_the_uninterrupted_bits(tmp_path):
    folder = tmp_path / "study"
    proc = _start(folder)
    _after_chunks(proc, folder, 2)
    proc.send_signal(signal.SIGINT)
    tic = time.monotonic()
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 130 and time.monotonic() - tic < STOP_SECONDS
    lines = [line for line in err.splitlines() if line.strip()]
    again = "jaxquad montecarlo " + shlex.join([*SIGNALLED, "--out", str(folder)])
    assert re.fullmatch(
        rf"jaxquad montecarlo: interrupted after chunk \d+ of 200; resume with: {re.escape(again)}", lines[-1]
    )
    assert "Traceback" not in err

    proc = _start(folder)  # the resumed run, killed in its turn
    done = len(list((folder / "chunks").iterdir()))
    _after_chunks(proc, folder, done + 2)
    proc.kill()
    proc.communicate(timeout=60)

    # The resumed and the uninterrupted study run as programs too: with the CLI's XLA flags.
    whole = tmp_path / "whole"
    resumed, uninterrupted = _start(folder), _start(whole)
    errs = [run.communicate(timeout=900)[1] for run in (resumed, uninterrupted)]
    assert (resumed.returncode, uninterrupted.returncode) == (0, 0), errs
    assert "  chunk 1/200  2/400 samples  (loaded from an earlier run)" in errs[0].splitlines()
    assert not list(folder.rglob("*.tmp"))
    for name in ("summary.json", "samples.csv"):
        assert (folder / name).read_bytes() == (whole / name).read_bytes()
    got, expected = _columns(folder), _columns(whole)
    for name in expected:
        np.testing.assert_array_equal(got[name], expected[name], err_msg=name)


def test_tuning_warns_of_diverging_best_gains_and_of_a_zero_gradient():
    from jaxquad.app import tune_warnings

    def record(iteration, grad_norm, diverged=None):
        out = {"iteration": iteration, "grad_norm": grad_norm}
        if diverged is not None:
            out["validation"] = {"loss": 1.0 / iteration, "diverged": diverged}
        return out

    healthy = [record(1, 0.5, 0), record(2, 0.0), record(3, 0.0), record(4, 0.3, 0)]
    assert tune_warnings.warnings(healthy) == []
    history = [record(1, 0.5, 0), record(2, 0.0), record(3, 0.0), record(4, 0.0, 2)]
    assert tune_warnings.warnings(history) == [
        "the best validated gains (iteration 4) diverge on 2 validation sample(s); do not fly them without checking",
        "the gradient has been zero since iteration 2: the gains do not move (every training sample diverged, or "
        "the tuned gains do not act on the objective)",
    ]


def test_a_study_summary_shows_n_a_for_statistics_without_a_value():
    from jaxquad.studies import montecarlo

    summary = {"metrics": {"pos_rms": {"median": float("nan"), "max": float("inf"), "mean": 1.5}}, "seed": 3}
    study = study_dir.finish(montecarlo.Study({}, np.zeros(1), summary), "paper", None, figures=False)
    assert study.summary == {
        "scenario": "paper",
        "metrics": {"pos_rms": {"median": "n/a", "max": "n/a", "mean": 1.5}},
        "seed": 3,
    }


def test_a_truncated_checkpoint_is_one_line(tmp_path):
    from jaxquad.app import tune_study
    from jaxquad.studies import tuning as tune

    (tmp_path / "checkpoint.npz").write_bytes(b"PK\x03\x04 cut short")
    state = tune.LoopState(*[np.zeros(()) for _ in tune.LoopState._fields])
    with pytest.raises(tune.TuneError, match=r"checkpoint.npz: the checkpoint cannot be read \(truncated or corrupt\)"):
        tune_study.NpzCheckpoints(tmp_path / "checkpoint.npz").load(state)


def test_a_study_is_not_resumed_on_another_device_count(whole, tmp_path, capsys):
    folder = tmp_path / "other_devices"
    shutil.copytree(whole, folder)
    marker = json.loads((folder / "run.json").read_text())
    (folder / "run.json").write_text(json.dumps({**marker, "settings": {**marker["settings"], "devices": 2}}))
    _refused(
        capsys,
        f"--out = '{folder}': holds a montecarlo run of other settings (devices: 2 -> 1); pass --overwrite to "
        "replace it or choose another --out",
        "montecarlo",
        *STUDY,
        "--out",
        folder,
    )


def _after_a_checkpoint(proc, folder, since: int = 0) -> None:
    """Wait until the tuning run in ``folder`` writes a checkpoint after ``since`` (ns)."""
    path = folder / "checkpoint.npz"
    deadline = time.monotonic() + 900
    while not (path.exists() and path.stat().st_mtime_ns > since):
        assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
        time.sleep(0.01)


@pytest.mark.slow  # about 1.5 minutes: four tuning runs, each compiling its gradient
def test_tuning_interrupted_by_sigint_then_killed_resumes_to_the_uninterrupted_gains(tmp_path):
    whole = tune_process(tmp_path / "whole")  # beside the interrupted ones
    folder = tmp_path / "tuned"
    proc = tune_process(folder)
    _after_a_checkpoint(proc, folder)
    proc.send_signal(signal.SIGINT)
    tic = time.monotonic()
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 130 and time.monotonic() - tic < STOP_SECONDS and "Traceback" not in err
    again = "jaxquad tune " + shlex.join([*TUNING, "--out", str(folder), "--resume"])
    assert (
        err.splitlines()[-1]
        == f"jaxquad tune: interrupted (it continues from its last checkpoint); resume with: {again}"
    )

    proc = tune_process(folder, "--resume")
    _after_a_checkpoint(proc, folder, (folder / "checkpoint.npz").stat().st_mtime_ns)
    proc.kill()
    proc.communicate(timeout=60)
    assert not (folder / "history.json").exists()  # killed before its end
    assert json.loads((folder / "run.json").read_text())["complete"] is False

    for run in (tune_process(folder, "--resume"), whole):
        err = run.communicate(timeout=900)[1]
        assert run.returncode == 0, err
    assert tuned(folder) == tuned(tmp_path / "whole")
