"""Monte Carlo studies: N closed-loop samples in fixed-size chunks, sharded over devices, resumable.

``montecarlo(doc, ...)`` draws the scenario's dispersed parameters (``jaxquad.studies.sampling``) and
simulates every sample with metrics and a coarse error series. Chunk ``c`` holds samples
``c·C … c·C + C − 1`` (C = chunk size); the last one is padded to C with samples beyond N, which
are simulated and dropped, so every chunk reuses one compiled function and memory is bounded for
any N. A chunk is one ``vmap`` (``Simulator.run_batch`` with gains, plant and x0 batched) whose
sample axis is sharded over a 1-D mesh of all devices (``NamedSharding``; C is a multiple of the
device count). Across hosts, call ``jax.distributed.initialize()`` first: every process draws the
whole chunk, feeds its own devices, and process 0 writes the files.

Per sample: the drawn parameters, every field of ``metrics.Metrics``, and two series at
``t_r = r · record_every``: ``pos_err_series`` ‖p − p_d‖ [m] and ``att_err_deg_series`` the attitude
error [deg] (NaN after a divergence).

Files in ``out_dir``:

* ``study.json``: the scenario, seed, dtype, N, C and their fingerprint (written first);
* ``chunks/chunk_NNNNNN.npz``: each finished chunk; a rerun with the same directory and study
  loads them instead of simulating again, and refuses a directory of another study;
* ``samples.npz`` (every column and series) and ``samples.csv`` (the same without the series);
* ``summary.json`` (``summarize``): statistics of every metric over the non-diverged samples, the
  failure rate with its Wilson 95 % interval, the diverged and the worst samples' indices;
* ``envelopes.png``, ``worst.png``, ``metrics.png`` (``plotting.save_study_figures``).
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import hashlib
import json
import math
import sys
import time
from pathlib import Path
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxquad import __version__
from jaxquad.app import io
from jaxquad.config import scenario as scenario_lib
from jaxquad.sim import metrics as metrics_lib
from jaxquad.sim.metrics import Metrics
from jaxquad.sim.rollout import Simulator
from jaxquad.studies import sampling

__all__ = [
    "SERIES",
    "STATISTICS",
    "Study",
    "StudyError",
    "montecarlo",
    "read_study",
    "sample_setup",
    "summarize",
    "wilson_interval",
]

SERIES = ("pos_err_series", "att_err_deg_series")
STATISTICS = ("mean", "median", "p5", "p95", "p99", "max")
Z95 = 1.959963984540054  # standard normal quantile of 0.975


class StudyError(ValueError):
    """A study directory does not match the requested study; the message is one line."""


class Study(NamedTuple):
    """Result of ``montecarlo``: ``columns`` {name: (N, ...) array} (``index``, drawn parameters,
    metrics, series), ``t`` (R,) the series' times [s] and ``summary`` (the summary.json dict)."""

    columns: dict
    t: np.ndarray
    summary: dict


def wilson_interval(failures: int, n: int, z: float = Z95) -> tuple:
    """Wilson score interval of a binomial proportion ``k/n``:

        (p̂ + z²/2n ± z √(p̂(1 − p̂)/n + z²/4n²)) / (1 + z²/n),   p̂ = k/n

    (z = 1.96 gives 95 %). Returns ``(low, high)``; ``(0, 1)`` when n = 0.
    """
    if n == 0:
        return 0.0, 1.0
    p = failures / n
    denominator = 1.0 + z * z / n
    center = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / denominator
    return max(0.0, center - half), min(1.0, center + half)


def _statistics(values: np.ndarray) -> dict:
    """Mean, median, 5/95/99th percentiles and max over axis 0 of (M,) or (M, 3) values."""
    if len(values) == 0:
        return dict.fromkeys(STATISTICS)
    percentiles = np.percentile(values, [50, 5, 95, 99], axis=0)
    return dict(zip(STATISTICS, (np.mean(values, axis=0), *percentiles, np.max(values, axis=0))))


def summarize(columns: dict, rank_by: str = "pos_rms_window", worst: int = 5) -> dict:
    """Statistics of a study's columns (those of ``Study``).

    Every metric of ``metrics.Metrics`` except ``diverged`` and ``diverge_time`` gets ``STATISTICS``
    over the non-diverged samples (per component for vector metrics); ``diverged`` gives the count,
    the rate with its Wilson 95 % interval and the indices (sorted); ``worst`` the ``worst``
    non-diverged samples with the largest ``rank_by``.
    """
    diverged = np.asarray(columns["diverged"], bool)
    index = np.asarray(columns["index"])
    n, failures = len(diverged), int(np.sum(diverged))
    ok = ~diverged
    metrics = {  # a nested metric's columns are named by dotted paths (metrics.named_arrays)
        name: _statistics(np.asarray(values)[ok])
        for name, values in columns.items()
        if name.split(".")[0] in Metrics._fields and name not in ("diverged", "diverge_time")
    }
    ranked = np.argsort(-np.asarray(columns[rank_by])[ok], kind="stable")[:worst]
    return {
        "samples": n,
        "diverged": {
            "count": failures,
            "rate": failures / n if n else None,
            "wilson95": list(wilson_interval(failures, n)),
            "indices": index[diverged],
            "times_s": np.asarray(columns["diverge_time"])[diverged],
        },
        "metrics": metrics,
        "worst": {"by": rank_by, "indices": index[ok][ranked], "values": np.asarray(columns[rank_by])[ok][ranked]},
    }


# ------------------------------------------------------------------------------------------------
# The study's configuration.
# ------------------------------------------------------------------------------------------------


def _resolve(doc: dict, n_samples, seed, chunk_size) -> dict:
    """``doc`` with the explicit arguments put into its ``[montecarlo]`` section, validated."""
    doc = copy.deepcopy(doc)
    section = doc.setdefault("montecarlo", {})
    for name, value in (("samples", n_samples), ("seed", seed), ("chunk_size", chunk_size)):
        if value is not None:
            section[name] = value
    scenario_lib.validate(doc)
    return doc


def _setting(doc: dict, name: str):
    return doc["montecarlo"].get(name, scenario_lib.SECTIONS["montecarlo"][name].default)


def _fingerprint(doc: dict, dtype_name: str) -> str:
    """SHA-256 of everything that determines the results: the scenario (less output locations) and dtype."""
    relevant = {k: v for k, v in doc.items() if k != "output"}
    relevant["montecarlo"] = {k: v for k, v in doc["montecarlo"].items() if k != "dir"}
    text = json.dumps({"config": relevant, "dtype": dtype_name}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def _record_steps(doc: dict, config) -> int:
    """Steps between two records of the series; ScenarioError unless record_every fits the run."""
    record_every = _setting(doc, "record_every")
    steps = record_every / config.step
    if abs(steps - round(steps)) > 1e-6 or round(steps) < 1 or config.n_steps % round(steps):
        raise scenario_lib.ScenarioError(
            f"montecarlo.record_every = {record_every!r}: expected a multiple of the step {config.step:g} s that "
            f"divides integration.duration = {config.duration:g} s"
        )
    return int(round(steps))


def read_study(study_dir) -> dict:
    """The ``study.json`` of a study directory; StudyError when there is none."""
    path = Path(study_dir) / "study.json"
    if not path.is_file():
        raise StudyError(f"--study = {str(study_dir)!r}: no study.json there (not a Monte Carlo study directory)")
    return json.loads(path.read_text())


def sample_setup(study: dict, setup: scenario_lib.Setup, index: int) -> scenario_lib.Setup:
    """``setup`` (the study's scenario, built) with the gains, plant and x0 of sample ``index``."""
    doc = study["config"]
    nominal = sampling.Sample(setup.gains, setup.plant, setup.x0)
    batch, _ = sampling.draw(
        jax.random.key(_setting(doc, "seed")),
        sampling.dispersions(doc),
        nominal,
        np.asarray([index]),
        setup.config.duration,
    )
    one = jax.tree.map(lambda leaf: leaf[0], batch)
    return setup._replace(gains=one.gains, plant=one.plant, x0=one.x0)


# ------------------------------------------------------------------------------------------------
# Running.
# ------------------------------------------------------------------------------------------------


@functools.lru_cache(maxsize=8)
def _chunk_rollout(scenario_json: str, dtype_name: str, record_steps: int):
    """The jitted rollout of a chunk: metrics and the two series (module docstring) of a batch.

    Cached on the scenario (less its ``[montecarlo]`` and ``[output]`` sections, which do not change
    the rollout), so studies of one scenario with other distributions reuse the compiled code.
    """
    setup = scenario_lib.build(json.loads(scenario_json), jnp.dtype(dtype_name))
    config = dataclasses.replace(setup.config, log_every=record_steps)
    simulator = Simulator(setup.controller, config, batch_axes=("gains", "plant", "x0"))

    def simulate(gains, plant, reference, x0):
        result = simulator.run_batch(gains, plant, reference, x0)
        traj = result.trajectory
        return result.metrics, (jnp.linalg.norm(traj.pos - traj.pos_des, axis=-1), jnp.rad2deg(traj.att_err))

    return jax.jit(simulate)


class _Chunks:
    """Draws and simulates the chunks of a study, sharded over a 1-D mesh of all devices."""

    def __init__(self, doc: dict, setup: scenario_lib.Setup, chunk_size: int, record_steps: int):
        self.size = chunk_size
        self.reference = setup.reference
        self.nominal = sampling.Sample(setup.gains, setup.plant, setup.x0)
        self.key = jax.random.key(_setting(doc, "seed"))
        self.dispersions = sampling.dispersions(doc)
        self.horizon = setup.config.duration
        rollout_doc = {k: v for k, v in doc.items() if k not in ("montecarlo", "output", "name")}
        self.simulate = _chunk_rollout(
            json.dumps(rollout_doc, sort_keys=True), jnp.dtype(setup.x0.pos.x.dtype).name, record_steps
        )
        mesh = Mesh(np.asarray(jax.devices()), ("sample",))
        self.sharded = NamedSharding(mesh, PartitionSpec("sample"))
        self.replicated = NamedSharding(mesh, PartitionSpec())

    def _global(self, array):
        """A host array as one global array sharded on its leading (sample) axis; each process
        supplies the shards of its own devices."""
        array = np.asarray(array)
        return jax.make_array_from_callback(array.shape, self.sharded, lambda index: array[index])

    def run(self, chunk: int, n_samples: int) -> dict:
        """Columns of chunk ``chunk`` (padding dropped): index, drawn values, metrics, series."""
        indices = chunk * self.size + np.arange(self.size)
        batch, drawn = sampling.draw_jit(self.key, self.dispersions, self.nominal, indices, self.horizon)
        batch = jax.tree.map(self._global, jax.device_get(batch))
        reference = jax.device_put(self.reference, self.replicated)
        out = self.simulate(batch.gains, batch.plant, reference, batch.x0)
        metrics, (pos_err, att_err) = multihost_utils.process_allgather(out, tiled=True)
        keep = indices < n_samples
        columns = {"index": indices[keep]}
        drawn_names = [d.name for d in self.dispersions] + [n for n in (sampling.ATTITUDE_AXIS,) if n in drawn]
        columns.update({name: np.asarray(drawn[name])[keep] for name in drawn_names})
        columns.update({name: value[keep] for name, value in metrics_lib.named_arrays(metrics).items()})
        columns.update({SERIES[0]: pos_err[keep], SERIES[1]: att_err[keep]})
        return columns


def _chunk_path(out_dir: Path, chunk: int) -> Path:
    return out_dir / "chunks" / f"chunk_{chunk:06d}.npz"


def _load_chunk(path: Path, fingerprint: str) -> dict:
    with np.load(path, allow_pickle=False) as data:
        columns = {name: data[name] for name in data.files}
    if str(columns.pop("fingerprint")) != fingerprint:
        raise StudyError(
            f"{path}: this chunk belongs to another study (fingerprint differs); delete the directory "
            "or choose another --out"
        )
    return columns


def _prepare_directory(out_dir: Path, record: dict) -> None:
    """Write study.json, or check that the one there describes the same study."""
    path = out_dir / "study.json"
    if path.is_file():
        found = json.loads(path.read_text()).get("fingerprint")
        if found != record["fingerprint"]:
            raise StudyError(
                f"--out = {str(out_dir)!r}: holds a study of another configuration, seed or dtype "
                f"(fingerprint {str(found)[:12]} != {record['fingerprint'][:12]}); choose another "
                "directory or delete it"
            )
    else:
        io.write_json(path, record)


def _report(
    chunk_no: int, n_chunks: int, done: int, n_samples: int, loaded: bool, rate: float | None, first: float | None
) -> None:
    """One progress line on stderr: chunk, samples, and samples/s with the ETA once a compiled chunk has run."""
    text = f"  chunk {chunk_no}/{n_chunks}  {done}/{n_samples} samples"
    if loaded:
        text += "  (loaded from an earlier run)"
    elif rate is not None:
        text += f"  {rate:.1f} samples/s  ETA {(n_samples - done) / rate:.0f} s"
    else:
        text += f"  (compiled and ran in {first:.1f} s)"
    print(text, file=sys.stderr, flush=True)


def _write_outputs(out_dir: Path, columns: dict, t: np.ndarray, summary: dict, title: str, figures: bool) -> None:
    from jaxquad.app import plotting

    io.write_npz(out_dir / "samples.npz", {**columns, "t": t})
    flat = {name: value for name, value in columns.items() if name not in SERIES}
    io.write_csv(out_dir / "samples.csv", flat)
    io.write_json(out_dir / "summary.json", summary)
    if figures:
        worst = np.searchsorted(columns["index"], np.asarray(summary["worst"]["indices"], columns["index"].dtype))
        plotting.save_study_figures(columns, t, worst, out_dir, title)


def montecarlo(
    doc: dict,
    n_samples: int | None = None,
    seed: int | None = None,
    out_dir=None,
    chunk_size: int | None = None,
    dtype=jnp.float64,
    progress: bool = False,
    figures: bool = True,
) -> Study:
    """Run a Monte Carlo study of a scenario (module docstring).

    Args:
        doc: a scenario dict (``scenario.load``); its ``[montecarlo]`` section gives the
            distributions and the defaults of the next three arguments.
        n_samples: number of samples N (default ``montecarlo.samples``).
        seed: PRNG seed (default ``montecarlo.seed``).
        out_dir: directory for the files of the module docstring, and for resuming; None keeps
            everything in memory.
        chunk_size: samples per chunk (default ``montecarlo.chunk_size``, at most N rounded up to
            the device count); a multiple of ``jax.device_count()``.
        dtype: float dtype of the simulation.
        progress: print chunks, samples/s and the ETA on stderr.
        figures: write the figures (with ``out_dir``).

    Raises ScenarioError (bad input) and StudyError (``out_dir`` holds another study) before
    anything is compiled.
    """
    doc = _resolve(doc, n_samples, seed, chunk_size)
    n_samples = _setting(doc, "samples")
    devices = jax.device_count()
    size = _setting(doc, "chunk_size")
    if size % devices:
        raise scenario_lib.ScenarioError(
            f"montecarlo.chunk_size = {size!r}: expected a multiple of the {devices} devices"
        )
    size = min(size, -(-n_samples // devices) * devices)
    doc["montecarlo"]["chunk_size"] = size
    setup = scenario_lib.build(doc, dtype)
    record_steps = _record_steps(doc, setup.config)
    dtype_name = jnp.dtype(dtype).name
    fingerprint = _fingerprint(doc, dtype_name)
    writer = out_dir is not None and jax.process_index() == 0
    if out_dir is not None:
        out_dir = Path(out_dir)
        record = {
            "fingerprint": fingerprint,
            "samples": n_samples,
            "seed": _setting(doc, "seed"),
            "chunk_size": size,
            "dtype": dtype_name,
            "jaxquad_version": __version__,
            "config": doc,
        }
        if writer:
            _prepare_directory(out_dir, record)

    n_chunks = -(-n_samples // size)
    chunks = _Chunks(doc, setup, size, record_steps)
    parts, done, simulated, seconds, first = [], 0, 0, 0.0, None
    for chunk in range(n_chunks):
        path = None if out_dir is None else _chunk_path(out_dir, chunk)
        loaded = path is not None and path.is_file()
        if loaded:
            columns = _load_chunk(path, fingerprint)
        else:
            tic = time.perf_counter()
            columns = chunks.run(chunk, n_samples)
            elapsed = time.perf_counter() - tic
            if first is None:
                first = elapsed  # includes compilation
            else:
                simulated, seconds = simulated + len(columns["index"]), seconds + elapsed
            if writer:
                io.write_npz(path, {**columns, "fingerprint": np.asarray(fingerprint)})
        parts.append(columns)
        done += len(columns["index"])
        if progress:
            _report(chunk + 1, n_chunks, done, n_samples, loaded, simulated / seconds if seconds else None, first)

    columns = {name: np.concatenate([part[name] for part in parts]) for name in parts[0]}
    t = np.arange(columns[SERIES[0]].shape[1]) * record_steps * setup.config.step
    summary = {
        "scenario": doc.get("name", "paper"),
        "dtype": dtype_name,
        "seed": _setting(doc, "seed"),
        "chunk_size": size,
        "fingerprint": fingerprint,
        "parameters": [d.name for d in sampling.dispersions(doc)],
        **summarize(columns, _setting(doc, "rank_by"), _setting(doc, "worst")),
    }
    if writer:
        _write_outputs(out_dir, columns, t, summary, f"({doc.get('name', 'paper')}, N = {n_samples})", figures)
    return Study(columns, t, io.to_jsonable(summary))
