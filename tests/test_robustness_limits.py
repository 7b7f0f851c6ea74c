"""Limits of what a run accepts and shows: results too large for memory refused before compiling by
``tune`` and ``compare``, finite first rows of a diverged run's trajectory, and the library's seeds."""

import json
import re

import numpy as np
import pytest
from cli_helpers import SETS, SHORT, _float64_after_each_command  # noqa: F401 (an autouse fixture)

from jaxquad.app import cli
from jaxquad.studies import montecarlo


def _main(capsys, *args) -> tuple:
    """``(exit code, the non-empty stderr lines, stdout)`` of ``jaxquad ARGS`` run in this process."""
    capsys.readouterr()
    code = cli.main([str(a) for a in args])
    captured = capsys.readouterr()
    return code, [line for line in captured.err.splitlines() if line.strip()], captured.out


@pytest.mark.parametrize(
    "command, args, samples_as, duration_as",
    [
        (
            "tune",
            [*SETS, "--set", "tune.bounds.mu1=[1.0, 50.0]", "--set", "tune.validation.samples=10000000000000"],
            "tune.validation.samples",
            "tune.validation.duration (default: integration.duration)",
        ),
        ("compare", ["--scenarios", "paper", "--samples", "10000000000000"], "--samples", "integration.duration"),
    ],
)
def test_tune_and_compare_refuse_results_too_large_for_memory_before_compiling(
    tmp_path, capsys, command, args, samples_as, duration_as
):
    out = tmp_path / "run"
    code, lines, _ = _main(capsys, command, *args, "--out", out)
    assert code == 2 and len(lines) == 1, lines
    line = lines[0]
    assert line.startswith(f"jaxquad {command}: error: the error series of the study (10000000000000 samples x ")
    assert (
        "more than half of this machine's" in line
        and f"use fewer {samples_as}, a larger montecarlo.record_every" in line
    )
    assert f"or a shorter {duration_as}" in line
    # Nothing that blocks the corrected rerun: at most the mark of a start that holds no results.
    assert (sorted(p.name for p in out.iterdir()) if out.exists() else []) in ([], ["run.json"])


@pytest.mark.parametrize(
    "overrides, diverges_by",
    [
        (["controller.attitude.mu1=2", "integration.duration=2", "metrics.window=1"], 2.0),  # docs/equations.md
        (["controller.attitude.mu1=1e30"], 0.0),  # diverges in its first step
    ],
)
def test_a_diverged_run_has_no_nan_none_or_inf_in_its_first_row_nor_summary(tmp_path, capsys, overrides, diverges_by):
    folder = tmp_path / "sim"
    sets = [item for override in [*SHORT, *overrides] for item in ("--set", override)]
    code, _, out = _main(capsys, "simulate", "--x64", *sets, "--out", folder)
    assert code == 0
    summary = json.loads((folder / "summary.json").read_text())
    assert summary["metrics"]["diverged"] is True and summary["metrics"]["diverge_time"] <= diverges_by
    assert not any(word in json.dumps(summary) for word in ("NaN", "Infinity", "null"))
    assert not any(word in out for word in ("nan", "None", "inf"))
    with np.load(folder / "trajectory.npz") as trajectory:
        assert {name: bool(np.isfinite(trajectory[name][0]).all()) for name in trajectory.files} == dict.fromkeys(
            trajectory.files, True
        )


@pytest.mark.parametrize("seed", [2**32, 2**64, -1, 1.0, True])
def test_a_library_study_refuses_a_seed_outside_32_bits_naming_it(paper_setup, seed):
    line = f"seed = {seed!r}: expected an integer in [0, 4294967295] (2**32 - 1)"
    with pytest.raises(montecarlo.StudyError, match=f"^{re.escape(line)}$"):
        montecarlo.montecarlo(paper_setup, (), 4, seed)
    with pytest.raises(montecarlo.StudyError):
        montecarlo.sample_setup(paper_setup, (), seed, 0)
