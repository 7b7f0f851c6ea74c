"""Careless and hostile input to gain tuning: tampered checkpoints are refused on resume (and an
untampered one still resumes bit for bit), bounds that name no gain, name one twice or none are
one TuneError naming what the user wrote, a validation where every sample diverges says when, and
settings that the run does not read are named."""

import json
import shutil
import time

import jax.numpy as jnp
import numpy as np
import pytest
from cli_helpers import TUNING, _float64_after_each_command, tune_process, tuned  # noqa: F401 (an autouse fixture)

from jaxquad.app import cli, study_dir, tune_study, tune_warnings
from jaxquad.app.commands import tune as tune_command
from jaxquad.config import identity, scenario
from jaxquad.config import tune_plan as tune_config
from jaxquad.studies import tuning as tune

ITERATIONS = 30  # TUNING's tune.iterations, each with a checkpoint
# One iteration of TUNING under divergence bounds that every sample crosses at once, with a setting
# that Adam does not read.
DIVERGING = ["--set", "tune.iterations=1", "--set", "divergence.max_position_error=0.001", "--set", "tune.candidates=3"]
# A refusal comes before compiling: well within this, while compiling the tuning run takes over 15 s.
BEFORE_COMPILING_SECONDS = 10.0


def _main(capsys, *args) -> tuple:
    """``(exit code, the non-empty stderr lines, seconds)`` of ``jaxquad ARGS`` run in this process."""
    capsys.readouterr()
    tic = time.perf_counter()
    try:
        code = cli.main([str(a) for a in args])
    except SystemExit as stop:  # the argument parser's refusal
        code = stop.code
    seconds = time.perf_counter() - tic
    return code, [line for line in capsys.readouterr().err.splitlines() if line.strip()], seconds


def _contents(folder) -> dict:
    """``{relative path: bytes}`` of every file under ``folder``."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def diverging(tmp_path_factory):
    """``(folder, stderr lines)`` of a finished tiny run, TUNING and DIVERGING (its checkpoint is
    that of its one iteration), in a process of its own."""
    folder = tmp_path_factory.mktemp("tuning") / "diverging"
    proc = tune_process(folder, *DIVERGING)
    err = proc.communicate(timeout=600)[1]
    assert proc.returncode == 0, err
    return folder, [line for line in err.splitlines() if line.strip()]


# Checkpoints ------------------------------------------------------------------------------------


def _arrays(path) -> dict:
    with np.load(path) as data:
        return {name: data[name] for name in data.files}


def _resaved(path, **changes) -> None:
    """The checkpoint at ``path`` re-saved with ``changes`` to its arrays and its old checksum."""
    np.savez(path, **{**_arrays(path), **changes})


def _forged(path, **changes) -> None:
    """The checkpoint at ``path`` re-saved with ``changes`` and a checksum recomputed to match them."""
    arrays = {**_arrays(path), **changes}
    arrays.pop("checksum")
    np.savez(path, **arrays, checksum=np.asarray(study_dir.checksum(arrays)))


def _other_xla_options(path) -> None:
    """A checkpoint, checksum and fingerprint in order, of the set-up under other XLA options."""
    setup = json.loads(str(_arrays(path)["setup"]))
    setup["xla_flags.xla_cpu_use_multi_output_fusion"] = "false"
    text = json.dumps(setup, sort_keys=True)
    _forged(path, setup=np.asarray(text), fingerprint=np.asarray(identity.fingerprint(setup)))


def _leaf_changed(path) -> None:
    leaf = _arrays(path)["leaf_0000"]
    _resaved(path, leaf_0000=leaf + np.asarray(1e-3, leaf.dtype))


CORRUPT = "the checkpoint is corrupt (its contents do not match its checksum); pass --overwrite to start again"


@pytest.mark.parametrize(
    "tamper, problem",
    [
        (lambda path: _resaved(path, iteration=np.asarray(-5)), CORRUPT),
        (_leaf_changed, CORRUPT),
        (lambda path: _resaved(path, history=np.asarray("[]")), CORRUPT),
        (
            lambda path: _forged(path, iteration=np.asarray(-5)),
            "the checkpoint does not fit together (iteration -5 after 1 history records); pass --overwrite to "
            "start again",
        ),
        (
            lambda path: _forged(path, history=np.asarray(json.dumps([{"iteration": 1}] * 555))),
            "the checkpoint does not fit together (iteration 1 after 555 history records); pass --overwrite to "
            "start again",
        ),
        (
            lambda path: np.savez(path, **{k: v for k, v in _arrays(path).items() if k != "checksum"}),
            "not a tuning checkpoint (it holds no checksum or no set-up); pass --overwrite to start again",
        ),
        (
            _other_xla_options,
            "a checkpoint of another tuning set-up (xla_flags.xla_cpu_use_multi_output_fusion: 'false' -> "
            "'true'); resume refused, pass --overwrite to start again",
        ),
    ],
    ids=[
        "iteration -5",
        "a leaf changed",
        "history emptied",
        "forged iteration",
        "forged history",
        "no checksum",
        "other XLA options",
    ],
)
def test_a_tampered_checkpoint_is_refused_in_one_line_and_nothing_changes(diverging, tmp_path, capsys, tamper, problem):
    folder = tmp_path / "tuned"
    shutil.copytree(diverging[0], folder)
    checkpoint = folder / "checkpoint.npz"
    tamper(checkpoint)
    before = _contents(folder)
    code, lines, seconds = _main(capsys, "tune", *TUNING, *DIVERGING, "--out", folder, "--resume")
    assert (code, lines) == (2, [f"jaxquad tune: error: {checkpoint}: {problem}"])
    assert seconds < BEFORE_COMPILING_SECONDS
    assert _contents(folder) == before  # run.json still says complete, no file replaced


def test_the_library_refuses_a_tampered_checkpoint_too(diverging, tmp_path):
    """``tune_study.run(..., resume=True)``, as a script calls it, refuses before compiling."""
    folder = tmp_path / "tuned"
    shutil.copytree(diverging[0], folder)
    _leaf_changed(folder / "checkpoint.npz")
    before = _contents(folder)
    doc = scenario.load(overrides=[item for item in [*TUNING, *DIVERGING] if "=" in item])
    tic = time.perf_counter()
    with pytest.raises(tune.TuneError, match=r"checkpoint.npz: the checkpoint is corrupt"):
        plan = tune_study.check(doc, jnp.float64, evaluate=False)
        tune_study.run(plan, folder, resume=True, evaluate=False)
    assert time.perf_counter() - tic < BEFORE_COMPILING_SECONDS
    assert _contents(folder) == before


def test_a_checkpoint_with_another_number_of_state_arrays_is_refused(tmp_path):
    state = tune.LoopState(*[np.zeros(()) for _ in tune.LoopState._fields])
    store = tune_study.NpzCheckpoints(tmp_path / "c.npz")
    store.save(tune.Checkpoint(1, state, [{"iteration": 1}]))
    like = state._replace(method=(np.zeros(()), np.zeros(())))
    with pytest.raises(tune.TuneError, match=r"c.npz: the checkpoint holds 3 state arrays, not 4; pass --overwrite"):
        store.load(like)


@pytest.mark.slow  # three tuning runs of 20 s (over a minute on the loaded 2-core machine) each
def test_an_interrupted_run_resumes_to_the_uninterrupted_gains_bit_for_bit(tmp_path, capsys, monkeypatch):
    """Interrupted after iteration 12's checkpoint, then resumed: the same gains.toml and history as
    the run that was never interrupted. The first run is given --resume into an empty directory and
    says that it has nothing to resume."""
    whole, folder = tmp_path / "whole", tmp_path / "tuned"
    assert _main(capsys, "tune", *TUNING, "--out", whole)[0] == 0
    printer = tune_command._tune_printer

    def interrupted_after_12(*args, **kwargs):
        report = printer(*args, **kwargs)

        def progress(record):
            report(record)
            if record["iteration"] == 12:
                raise KeyboardInterrupt

        return progress

    with monkeypatch.context() as patch:
        patch.setattr(tune_command, "_tune_printer", interrupted_after_12)
        code, lines, _ = _main(capsys, "tune", *TUNING, "--out", folder, "--resume")
    assert code == 130 and "Traceback" not in "\n".join(lines)
    assert lines[0].endswith(f"into {folder} (nothing to resume: starting)")
    assert lines[-1].startswith("jaxquad tune: interrupted (it continues from its last checkpoint)")
    assert int(_arrays(folder / "checkpoint.npz")["iteration"]) == 12

    code, lines, _ = _main(capsys, "tune", *TUNING, "--out", folder, "--resume")
    assert code == 0, lines
    assert lines[0].endswith(f"into {folder} (resuming)")
    assert tuned(folder) == tuned(whole)
    history = json.loads((folder / "history.json").read_text())
    assert [r["iteration"] for r in history] == list(range(1, ITERATIONS + 1))


def test_resume_and_overwrite_together_are_refused(tmp_path, capsys):
    code, lines, seconds = _main(capsys, "tune", *TUNING, "--out", tmp_path / "out", "--resume", "--overwrite")
    assert (code, lines) == (2, ["jaxquad tune: error: argument --overwrite: not allowed with argument --resume"])
    assert seconds < BEFORE_COMPILING_SECONDS and not (tmp_path / "out").exists()


# Bounds -----------------------------------------------------------------------------------------


def _problem(paper_setup, bounds) -> tune.Problem:
    """A Problem of the paper scenario's gains with ``bounds``, without samples (refused before they are needed)."""
    return tune.Problem(
        paper_setup.controller, paper_setup.config, paper_setup.gains, bounds, paper_setup.reference, None
    )


MU1 = ("attitude", "mu1")


@pytest.mark.parametrize(
    "bounds, message",
    [
        (
            (tune.Bound(("attitude", "mu9"), 1.0, 50.0),),
            r"^Bound.path = \('attitude', 'mu9'\): names no gain of this law; expected a tuple of field names "
            r"\(tune.resolve\(gains, name\) gives it\), one of: position.theta, .*attitude.mu1, ",
        ),
        (
            (tune.Bound("attitude.mu1", 1.0, 50.0),),
            r"^Bound.path = 'attitude.mu1': names no gain of this law; expected a tuple of field names",
        ),
        ((tune.Bound(("attitude",), 1.0, 50.0),), r"^Bound.path = \('attitude',\): names no gain of this law"),
        (
            (tune.Bound(MU1, 1.0, 50.0), tune.Bound(MU1, 2.0, 40.0)),
            r"^tune.bounds.attitude.mu1 = \[2.0, 40.0\]: the gain is bounded twice \(also "
            r"tune.bounds.attitude.mu1 = \[1.0, 50.0\]\); expected once$",
        ),
        (
            (),
            r"^tune.bounds = \(\): expected a non-empty tuple of Bound \(the tuned gains: without one, nothing is "
            r"tuned\)$",
        ),
        (
            (tune.Bound(MU1, "1", 50.0),),
            r"^tune.bounds.attitude.mu1 = \['1', 50.0\]: expected numbers 0 <= low < high$",
        ),
        ((tune.Bound(MU1, 1.0, 50.0, "mu1 of my study"),), None),  # accepted: tunes (refused below for samples)
    ],
    ids=["no such gain", "a string path", "a section", "twice", "none", "a string bound", "accepted"],
)
def test_bounds_that_name_no_gain_one_twice_or_none_are_one_tune_error(paper_setup, bounds, message):
    if message is None:
        tune.check_bounds(paper_setup.gains, bounds)
        return
    with pytest.raises(tune.TuneError, match=message):
        tune.tune(_problem(paper_setup, bounds), tune.Settings(iterations=1))
    with pytest.raises(tune.TuneError, match=message):
        tune.landscape(_problem(paper_setup, bounds), [0.0])


def test_a_bound_is_named_as_the_user_wrote_it(paper_setup):
    """The scenario names mu1 ``tune.bounds.mu1``; built in float32 (under x64, as a script may), the
    start 49.9999999 rounds to the bound 50, which only the float32 check sees: its error names the
    key the user wrote, not the field path ``tune.bounds.attitude.mu1``."""
    doc = scenario.load(overrides=["tune.bounds.mu1=[1.0, 50.0]", "controller.attitude.mu1=49.9999999"])
    tune_config.check(doc)  # nothing built: the start is checked in the run's dtype by plan
    problem = tune_config.plan(doc, jnp.float64).problem  # in float64 the start lies inside
    assert [b.key for b in problem.bounds] == ["tune.bounds.mu1"]
    message = r"^tune.bounds.mu1 = \[1.0, 50.0\]: the gain starts at 50.0, outside; expected 1.0 < value < 50.0$"
    with pytest.raises(tune.TuneError, match=message):
        tune_config.plan(doc, jnp.float32)


# What the run reports ---------------------------------------------------------------------------


def test_a_validation_where_every_sample_diverges_says_when_and_unread_settings_are_named(diverging):
    """Divergence bounds that every sample crosses at once: the validation line gives the time of
    the first divergence, never ``nan m``; and tune.candidates, a setting of the line search, is
    named as having no effect on Adam, on stderr and in report.json."""
    folder, lines = diverging
    unread = 'tune.candidates = 3 has no effect with tune.method = "adam" (read by lbfgs, line_search, hybrid)'
    assert f"  warning: {unread}" in lines
    history = json.loads((folder / "history.json").read_text())
    validation = history[-1]["validation"]
    assert validation["diverged"] == 2 and 0.0 <= validation["diverge_time"] < 0.5
    shown = [line for line in lines if line.lstrip().startswith("validation")]
    assert len(shown) == 1
    assert shown[0].endswith(f"diverged at t = {validation['diverge_time']:.3f} s (the first of all 2 samples)")
    assert "nan" not in "\n".join(lines)
    assert json.loads((folder / "report.json").read_text())["warnings"][0] == unread


@pytest.mark.parametrize(
    "overrides, expected",
    [
        ([], []),
        (["tune.learning_rate=0.05", "tune.sigma=0.5"], []),  # the defaults: nothing changes either way
        (["tune.starts=2", "tune.sigma=0.3", "tune.seed=4"], []),  # the extra starts read them
        (
            ["tune.method='cmaes'", "tune.learning_rate=0.1", "tune.gradient='forward'", "tune.sigma=0.3"],
            [
                'tune.learning_rate = 0.1 has no effect with tune.method = "cmaes" (read by adam, lbfgs, line_search, '
                "hybrid)",
                'tune.gradient = "forward" has no effect with tune.method = "cmaes" (read by adam, lbfgs, '
                "line_search, hybrid)",
            ],
        ),
        (["tune.method='cmaes'", "tune.learning_rate=0.1", "tune.diagnose=true"], []),  # the diagnosis reads it
        (
            ["tune.sigma=0.3"],
            [
                'tune.sigma = 0.3 has no effect with tune.method = "adam" (read by cmaes, hybrid, and the gradient '
                "methods with tune.starts > 1)"
            ],
        ),
        (
            ["tune.method='random'", "tune.sigma=0.3", "tune.cmaes_fraction=0.5"],
            [
                'tune.sigma = 0.3 has no effect with tune.method = "random" (read by cmaes, hybrid, and the '
                "gradient methods with tune.starts > 1)",
                'tune.cmaes_fraction = 0.5 has no effect with tune.method = "random" (read by hybrid)',
            ],
        ),
        (
            ["tune.method='lbfgs'", "tune.gradient_samples=4"],
            ['tune.gradient_samples = 4 has no effect with tune.method = "lbfgs" (read by line_search, hybrid)'],
        ),
        (
            ["controller.kind='se3'", "tune.bounds.k_x=[0.1, 50.0]", "tune.switching='tanh'"],
            [
                'tune.bounds.mu1 = [1.0, 50.0] has no effect with controller.kind = "se3" (a gain of another law)',
                'tune.switching = "tanh" has no effect with controller.kind = "se3" (a law without switching)',
            ],
        ),
        (
            ["tune.objective.alpha=0.5"],
            ['tune.objective.alpha = 0.5 has no effect unless tune.objective.aggregate = "cvar"'],
        ),
        (["tune.objective.alpha=0.5", "tune.objective.aggregate='cvar'"], []),
        (
            ["tune.bounds.k_x=[0.1, 50.0]"],
            ['tune.bounds.k_x = [0.1, 50.0] has no effect with controller.kind = "qabc_qasmc" (a gain of another law)'],
        ),
    ],
)
def test_settings_the_run_does_not_read_are_named(overrides, expected):
    doc = scenario.load(overrides=["tune.bounds.mu1=[1.0, 50.0]", *overrides])
    assert tune_warnings.unread(doc) == expected
