"""Monte Carlo studies: the typed study, its directory (files, resuming), reproducibility, chunking,
sharding, divergence, CLI."""

import dataclasses
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from jaxquad.app import study_dir
from jaxquad.config import dispersion, scenario, schema, study_plan
from jaxquad.sim import blocks
from jaxquad.sim.metrics import Metrics, named_arrays
from jaxquad.sim.rollout import Simulator
from jaxquad.studies import montecarlo, sampling, statistics

ROOT = Path(__file__).resolve().parents[1]
SHORT = ["integration.duration=2", "metrics.window=1", "metrics.settle_time=1", "montecarlo.record_every=0.25"]
DISTRIBUTIONS = [
    "montecarlo.truth.mass.amplitude={ kind = 'uniform', low = 0.1, high = 0.3 }",
    "montecarlo.truth.inertia.phase={ kind = 'normal', mean = 0.0, std = 1.0 }",
    "montecarlo.initial.position={ kind = 'normal', mean = 0.0, std = 0.5 }",
    "montecarlo.initial.attitude_deg={ kind = 'uniform', low = 0.0, high = 30.0 }",
]
# mu1 = 2 breaks the loop (docs/equations.md, "Gains that break the loop"): those samples diverge at about 1.2 s.
BREAKING = ["montecarlo.controller.attitude.mu1={ kind = 'choice', values = [2.0, 10.0], weights = [1.0, 2.0] }"]
N, SEED, CHUNK = 10, 3, 4  # three chunks, the last one padded
DOUBLE = sampling.parameter("initial.position", sampling.Normal(0.0, 0.5))


def _study(n=N, seed=SEED, chunk=CHUNK):
    return [f"montecarlo.samples={n}", f"montecarlo.seed={seed}", f"montecarlo.chunk_size={chunk}"]


def _doc(overrides=()):
    return scenario.load(overrides=SHORT + DISTRIBUTIONS + BREAKING + _study() + list(overrides))


def _same_columns(a: dict, b: dict, rtol=0.0):
    """Equal columns: bitwise (``rtol = 0``), or to a relative tolerance (NaN equal to NaN)."""
    assert sorted(a) == sorted(b)
    for name in a:
        if rtol:
            np.testing.assert_allclose(a[name], b[name], rtol=rtol, atol=rtol, err_msg=name)
        else:
            np.testing.assert_array_equal(a[name], b[name], err_msg=name)


@pytest.fixture(scope="module")
def setup():
    """The scenario's Setup, shared by the typed studies (which then reuse one compiled chunk)."""
    return scenario.build(_doc(), jnp.float64)


def _typed(setup, **kwargs):
    """The typed study of ``_doc()``'s setup and dispersions, with ``kwargs`` over its settings."""
    dispersions = dispersion.dispersions(_doc(), setup.gains)
    arguments = {"samples": N, "seed": SEED, "chunk_size": CHUNK, "record_every": 0.25, **kwargs}
    return montecarlo.montecarlo(setup, dispersions, arguments.pop("samples"), arguments.pop("seed"), **arguments)


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    out = tmp_path_factory.mktemp("study")
    return out, study_dir.run(_doc(), out)


def test_study_writes_columns_summary_and_figures(study):
    out, result = study
    summary = json.loads((out / "summary.json").read_text())
    assert summary == result.summary
    assert summary["samples"] == N and summary["parameters"] == [
        "truth.mass.amplitude",
        "truth.inertia.phase",
        "initial.position",
        "initial.attitude_deg",
        "controller.attitude.mu1",
    ]
    for name in ("pos_rms_window", "att_rms_window_deg", "thrust_peak"):
        entry = summary["metrics"][name]
        assert set(entry) == set(statistics.STATISTICS)
        assert entry["p5"] <= entry["median"] <= entry["p95"] <= entry["p99"] <= entry["max"]
    assert len(summary["metrics"]["torque_peak"]["p95"]) == 3
    assert len(summary["worst"]["indices"]) == 5
    with np.load(out / "samples.npz") as data:
        _same_columns({k: data[k] for k in data.files if k != "t"}, result.columns)
        np.testing.assert_allclose(data["t"], np.arange(8) * 0.25)
        assert data["pos_err_series"].shape == (N, 8)
        np.testing.assert_allclose(
            data["pos_err_series"][:, 0],
            np.linalg.norm([-4.0, 3.0, 2.5] + data["initial.position"], axis=1),
            rtol=1e-12,
        )
    header, *rows = (out / "samples.csv").read_text().splitlines()
    assert len(rows) == N and header.startswith("index,truth.mass.amplitude,truth.inertia.phase[0]")
    assert sorted(p.name for p in (out / "chunks").iterdir()) == [f"chunk_00000{i}.npz" for i in range(3)]
    for name in ("envelopes.png", "worst.png", "metrics.png"):
        data = (out / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000
    assert not list(out.rglob(".*"))  # no temporary files left behind


def test_diverged_samples_are_counted_excluded_and_change_no_other_sample(study, setup):
    _, result = study
    columns, summary = result.columns, result.summary
    breaking = columns["controller.attitude.mu1"] == 2.0
    diverged = columns["diverged"]
    assert diverged.sum() >= 2 and not np.any(diverged & ~breaking)
    assert np.all(columns["diverge_time"][diverged] < 2.0) and np.all(np.isnan(columns["diverge_time"][~diverged]))
    assert np.all(np.isnan(columns["pos_err_series"][diverged, -1]))
    assert summary["diverged"]["count"] == int(diverged.sum())
    assert summary["diverged"]["indices"] == np.flatnonzero(diverged).tolist()
    assert summary["diverged"]["wilson95"] == list(statistics.wilson_interval(int(diverged.sum()), N))
    # Statistics are over the non-diverged samples alone.
    assert summary["metrics"]["pos_rms_window"]["median"] == np.median(columns["pos_rms_window"][~diverged])
    assert summary["metrics"]["thrust_peak"]["max"] == np.max(columns["thrust_peak"][~diverged])
    assert set(summary["worst"]["indices"]).isdisjoint(np.flatnonzero(diverged))
    # The same study without the breaking gains: every other sample is bitwise the same.
    kept = tuple(d for d in dispersion.dispersions(_doc(), setup.gains) if d.gain is None)
    clean = montecarlo.montecarlo(setup, kept, N, SEED, chunk_size=CHUNK, record_every=0.25)
    assert not clean.columns["diverged"].any()
    for name in tuple(n for n in columns if n.split(".")[0] in Metrics._fields) + montecarlo.SERIES:
        np.testing.assert_array_equal(columns[name][~breaking], clean.columns[name][~breaking], err_msg=name)


def test_same_seed_gives_a_bitwise_identical_summary(study, setup, tmp_path):
    out, result = study
    study_dir.run(_doc(), tmp_path)
    assert (tmp_path / "summary.json").read_bytes() == (out / "summary.json").read_bytes()
    other = _typed(setup, seed=SEED + 1)
    assert not np.array_equal(other.columns["pos_rms"], result.columns["pos_rms"])


def test_chunked_equals_unchunked(study):
    """The draws are bitwise equal; the simulated values to rounding, as XLA vectorises a batch of
    another width differently (a study is bitwise reproducible for a given chunk size)."""
    _, result = study
    whole = study_dir.run(_doc(_study(chunk=N)))
    for name in result.summary["parameters"] + ["initial.attitude_axis", "index"]:
        np.testing.assert_array_equal(whole.columns[name], result.columns[name])
    _same_columns(whole.columns, result.columns, rtol=1e-12)
    assert whole.summary["diverged"] == result.summary["diverged"]


def test_blocks_of_lanes_equal_one_vmap_to_rounding(setup, monkeypatch):
    """A device's share run as a ``lax.map`` over blocks (here 2 blocks of 2 lanes) gives the one-vmap
    chunk's draws bitwise and its simulated values to rounding (the vector width differs)."""
    whole = _typed(setup)
    monkeypatch.setattr(blocks, "BLOCK_BYTES", 2 * 8)
    assert blocks.block_lanes(CHUNK, 8) == 2
    blocked = _typed(setup)
    for name in blocked.summary["parameters"] + ["initial.attitude_axis", "index"]:
        np.testing.assert_array_equal(blocked.columns[name], whole.columns[name])
    _same_columns(blocked.columns, whole.columns, rtol=1e-12)
    assert blocked.summary["diverged"]["count"] == whole.summary["diverged"]["count"] > 0


def test_resumed_equals_uninterrupted(study, tmp_path, capsys):
    out, _ = study
    # An interrupted run: study.json and the first chunk were written, nothing else.
    (tmp_path / "chunks").mkdir()
    shutil.copy(out / "study.json", tmp_path / "study.json")
    shutil.copy(out / "chunks" / "chunk_000000.npz", tmp_path / "chunks" / "chunk_000000.npz")
    first = (tmp_path / "chunks" / "chunk_000000.npz").stat().st_mtime_ns
    study_dir.run(_doc(), tmp_path, progress=True)
    err = capsys.readouterr().err
    assert "chunk 1/3  4/10 samples  (loaded from an earlier run)" in err and "chunk 3/3  10/10 samples" in err
    assert (tmp_path / "chunks" / "chunk_000000.npz").stat().st_mtime_ns == first
    for name in ("summary.json", "samples.csv"):
        assert (tmp_path / name).read_bytes() == (out / name).read_bytes()


def test_a_directory_of_another_study_is_refused_before_compiling(study):
    out, _ = study
    tic = time.perf_counter()
    with pytest.raises(study_dir.StudyDirError, match=r"^--out = .*: holds a study of another configuration"):
        study_dir.run(_doc(_study(seed=SEED + 1)), out)
    assert time.perf_counter() - tic < 5.0


def test_a_sample_alone_gives_the_studys_metrics(study):
    out, result = study
    recorded = scenario.validate(study_dir.read_study(out)["config"])
    setup = scenario.build(recorded, jnp.float64)
    simulator = Simulator(setup.controller, dataclasses.replace(setup.config, log_every=0))
    columns = result.columns
    for k in (int(np.argmax(columns["diverged"])), int(np.argmin(columns["diverged"]))):
        one = study_plan.sample_setup(recorded, setup, k)
        metrics = simulator.run(one.gains, one.plant, one.reference, one.x0).metrics
        for name, value in named_arrays(metrics).items():
            np.testing.assert_allclose(value, columns[name][k], rtol=0, atol=1e-10, err_msg=f"sample {k}: {name}")


def test_wilson_interval_against_known_values():
    # Wilson (1927) score interval, 95 %: 0/10 -> [0, 0.2775]; 5/10 -> [0.2366, 0.7634].
    np.testing.assert_allclose(statistics.wilson_interval(0, 10), (0.0, 0.27753), atol=1e-5)
    np.testing.assert_allclose(statistics.wilson_interval(5, 10), (0.23659, 0.76341), atol=1e-5)
    for k, n in ((1, 1000), (37, 250), (999, 1000)):
        ci = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        np.testing.assert_allclose(statistics.wilson_interval(k, n), (ci.low, ci.high), rtol=1e-9)


def test_ranking_metrics_are_scalar_metrics(study):
    _, result = study
    for name in schema.RANKING_METRICS:
        assert name in Metrics._fields and result.columns[name].shape == (N,), name


@pytest.mark.parametrize(
    "override, message",
    [
        ("montecarlo.samples=0", "montecarlo.samples = 0: expected an integer >= 1"),
        ("montecarlo.chunk_size=0", "montecarlo.chunk_size = 0: expected an integer >= 1"),
        ("montecarlo.seed=-1", "montecarlo.seed = -1: expected an integer >= 0 and <= 4294967295"),
    ],
)
def test_bad_study_settings_are_errors_naming_the_key(override, message):
    with pytest.raises(scenario.ScenarioError) as info:
        study_dir.run(_doc([override]))
    assert str(info.value) == message


def test_record_interval_must_fit_the_run():
    with pytest.raises(
        scenario.ScenarioError,
        match=r"^montecarlo.record_every = 0.3: expected a multiple of the step 0.001 s that divides the duration 2 s$",
    ):
        study_dir.run(_doc(["montecarlo.record_every=0.3"]))


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(samples=0), "samples = 0: expected an integer >= 1"),
        (dict(seed=-1), "seed = -1: expected an integer in [0, 4294967295]"),
        (dict(chunk_size=2.5), "chunk_size = 2.5: expected an integer >= 1"),
        (dict(record_every=0.3), "record_every = 0.3: expected a multiple of the step 0.001 s"),
        (dict(rank_by="pos"), "rank_by = 'pos': expected one of pos_rms, "),
        (dict(dispersions=(DOUBLE, DOUBLE)), "dispersions = ['initial.position', 'initial.position']: expected "),
    ],
)
def test_bad_arguments_of_the_typed_study_are_errors_naming_them(kwargs, message, setup):
    arguments = {"dispersions": (), "samples": N, "seed": SEED, "record_every": 0.25, **kwargs}
    positional = [arguments.pop(name) for name in ("dispersions", "samples", "seed")]
    with pytest.raises(montecarlo.StudyError) as info:
        montecarlo.montecarlo(setup, *positional, **arguments)
    assert str(info.value).startswith(message)


class _MemoryStore:
    """A chunk store in a dict (``montecarlo.ChunkStore``)."""

    def __init__(self):
        self.saved = {}

    def load(self, chunk):
        return self.saved.get(chunk)

    def save(self, chunk, columns):
        self.saved[chunk] = columns


def test_the_typed_study_equals_the_study_of_its_scenario_file(study, setup):
    """The scenario's setup and dispersions passed in Python give the study's columns bitwise; the
    store is given every simulated chunk, and a rerun loads them all."""
    _, result = study
    store, done = _MemoryStore(), []
    _same_columns(_typed(setup, store=store).columns, result.columns)
    assert sorted(store.saved) == [0, 1, 2]
    _same_columns(_typed(setup, store=store, progress=done.append).columns, result.columns)
    assert [(d.chunk, d.done, d.loaded) for d in done] == [(0, 4, True), (1, 8, True), (2, 10, True)]


def _cli(*args):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    env.pop("XLA_FLAGS", None)
    return subprocess.run(
        [sys.executable, "-m", "jaxquad.app.cli", *args], capture_output=True, text=True, cwd=ROOT, env=env, timeout=900
    )


def test_cli_study_sharded_over_two_devices_equals_one_device_and_reruns_a_sample(study, tmp_path):
    _, result = study
    sets = [item for override in SHORT + DISTRIBUTIONS + BREAKING for item in ("--set", override)]
    proc = _cli(
        "montecarlo",
        "--samples",
        str(N),
        "--seed",
        str(SEED),
        "--chunk-size",
        str(CHUNK),
        "--x64",
        "--devices",
        "2",
        "--out",
        str(tmp_path / "mc"),
        *sets,
    )
    assert proc.returncode == 0, proc.stderr
    assert "2 device(s) (cpu), process 0 of 1" in proc.stderr and "samples/s  ETA" in proc.stderr
    assert "Wilson 95 % interval" in proc.stdout
    # Two devices run half a chunk each: equal to rounding (see test_chunked_equals_unchunked).
    sharded = json.loads((tmp_path / "mc" / "summary.json").read_text())
    # The device count changes the bits, so it is part of the fingerprint: a study is never resumed on another.
    assert sharded["fingerprint"] != result.summary["fingerprint"]
    assert (
        sharded["diverged"] == result.summary["diverged"]
        and sharded["worst"]["indices"] == result.summary["worst"]["indices"]
    )
    with np.load(tmp_path / "mc" / "samples.npz") as data:
        _same_columns({k: data[k] for k in data.files if k != "t"}, result.columns, rtol=1e-12)

    k = result.summary["worst"]["indices"][0]
    proc = _cli("simulate", "--study", str(tmp_path / "mc"), "--sample", str(k))
    assert proc.returncode == 0, proc.stderr
    single = json.loads((tmp_path / "mc" / f"sample_{k}" / "summary.json").read_text())
    assert single["dtype"] == "float64" and single["study"]["sample"] == k
    for name in (
        "pos_rms",
        "pos_rms_window",
        "att_rms_window_deg",
        "thrust_peak",
        "torque_peak",
        "estimates_final.psi_hat",
    ):
        np.testing.assert_allclose(single["metrics"][name], result.columns[name][k], rtol=0, atol=1e-10)
    assert (tmp_path / "mc" / f"sample_{k}" / "errors.png").is_file()


@pytest.mark.parametrize(
    "args, line",
    [
        (
            ("montecarlo", "--samples", "0"),
            "jaxquad montecarlo: error: --samples = 0: expected an integer >= 1",  # the option as typed
        ),
        (("montecarlo", "--devices", "0"), "jaxquad montecarlo: error: --devices = 0: expected an integer >= 1"),
        (
            ("montecarlo", "--set", "montecarlo.truth.mass.amplitude={ kind = 'uniform', low = 0.3, high = 0.1 }"),
            "jaxquad montecarlo: error: montecarlo.truth.mass.amplitude.high = 0.1: expected >= "
            "montecarlo.truth.mass.amplitude.low = 0.3 in every component",
        ),
        (
            ("simulate", "--study", "nowhere", "--sample", "0"),
            "jaxquad simulate: error: --study = 'nowhere': no study.json there (not a Monte Carlo study directory)",
        ),
    ],
)
def test_cli_rejects_bad_input_in_one_line_before_compiling(args, line, tmp_path):
    proc = _cli(*args, *(("--out", str(tmp_path / "out")) if args[0] == "montecarlo" else ()))
    assert proc.returncode == 2
    assert [text for text in proc.stderr.splitlines() if text.strip()] == [line]
    assert not (tmp_path / "out").exists()
