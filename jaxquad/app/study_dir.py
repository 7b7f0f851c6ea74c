"""A Monte Carlo study of a scenario in a directory: what ``jaxquad montecarlo`` runs.

``run(plan, out_dir)`` runs ``studies.montecarlo`` on a StudyPlan (``config.study_plan.plan``: the
resolved scenario, its Setup, dispersions, settings and fingerprint) with the chunk files of
``out_dir`` as its chunk store, after checking that its results fit in memory (``fits``). Files in
``out_dir`` (process 0 writes them):

* ``study.json``: the scenario's document, seed, dtype, platform (``config.study_plan.platform``), N, C,
  the study's settings and their fingerprint (``config.identity``: written first); a rerun into a
  directory of another study is refused, naming the keys that differ;
* ``chunks/chunk_NNNNNN.npz``: each finished chunk with the fingerprint, its number and a checksum;
  a rerun with the same directory and study loads them instead of simulating again, and recomputes
  a chunk file that is truncated, corrupt, another chunk's or another study's (``ChunkFiles``);
* ``samples.npz`` (every column and series) and ``samples.csv`` (the same without the series);
* ``summary.json``: the study's summary (``statistics.summarize``) with the scenario's name and the fingerprint;
* ``envelopes.png``, ``worst.png``, ``metrics.png`` (``plotting.save_study_figures``).
"""

from __future__ import annotations

import hashlib
import json
import sys
import time
import zipfile
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad import __version__
from jaxquad.app import io, memory
from jaxquad.app.progress import Line
from jaxquad.app.settings_diff import differences
from jaxquad.config import study_plan as study_config
from jaxquad.config.study_plan import StudyPlan
from jaxquad.config.typed import Scenario
from jaxquad.studies import montecarlo

__all__ = [
    "ChunkFiles",
    "ProgressPrinter",
    "StudyDirError",
    "checksum",
    "finish",
    "fits",
    "open_store",
    "read_study",
    "run",
]


class StudyDirError(ValueError):
    """A study directory that does not match the requested study; the message is one line."""


_RECORD = ("fingerprint", "samples", "seed", "chunk_size", "dtype", "platform", "jaxquad_version", "config", "settings")


def _read_record(path: Path, shown: str) -> dict:
    """The ``study.json`` at ``path`` (of the directory ``shown``, for the messages), checked:
    StudyDirError when it cannot be read, is not a study record or is from another version."""
    try:
        record = json.loads(path.read_text())
    except OSError as err:
        raise StudyDirError(f"{shown}: its study.json cannot be read ({err.strerror})") from None
    except (UnicodeDecodeError, json.JSONDecodeError):
        record = None
    version = record.get("jaxquad_version") if isinstance(record, dict) else None
    if version is not None and version != __version__:
        raise StudyDirError(
            f"{shown}: holds a study of jaxquad {version} (this is {__version__}); rerun it into another directory"
        )
    if not isinstance(record, dict) or any(key not in record for key in _RECORD):
        raise StudyDirError(
            f"{shown}: its study.json is corrupt (not a study record); delete the directory or choose another one"
        )
    return record


def read_study(study_dir) -> dict:
    """The ``study.json`` of a study directory; StudyDirError when there is none or it is not usable."""
    path, shown = Path(study_dir) / "study.json", f"--study = {str(study_dir)!r}"
    if not path.is_file():
        raise StudyDirError(f"{shown}: no study.json there (not a Monte Carlo study directory)")
    return _read_record(path, shown)


def checksum(columns: dict) -> str:
    """SHA-256 of a chunk's columns (or of any named arrays): each name, dtype, shape and bytes, in name order."""
    digest = hashlib.sha256()
    for name in sorted(columns):
        array = np.ascontiguousarray(columns[name])
        digest.update(f"{name}:{array.dtype.str}:{array.shape}:".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


_CHUNK_KEYS = ("fingerprint", "chunk", "checksum")  # what a chunk file holds beside its columns


class ChunkFiles:
    """The chunk store of a study directory (``montecarlo.ChunkStore``): ``chunks/chunk_NNNNNN.npz``
    with the study's fingerprint, the chunk's number and a checksum of its columns (whose ``index``
    are its samples); only the ``writer`` process saves. A file that is not the chunk asked for
    (truncated, corrupt, another chunk's or another study's) is named on stderr and recomputed."""

    def __init__(self, out_dir: Path, fingerprint: str, writer: bool, samples: int, chunk_size: int):
        self.out_dir, self.fingerprint, self.writer = out_dir, fingerprint, writer
        self.samples, self.chunk_size = samples, chunk_size

    def _path(self, chunk: int) -> Path:
        return self.out_dir / "chunks" / f"chunk_{chunk:06d}.npz"

    def _verified(self, path: Path, chunk: int) -> tuple:
        """``(columns, None)`` of a chunk file that holds chunk ``chunk`` of this study, else ``(None, why not)``."""
        try:
            with np.load(path, allow_pickle=False) as data:
                columns = {name: data[name] for name in data.files}
            found = {key: str(columns.pop(key)) for key in _CHUNK_KEYS}
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile):
            return None, "truncated or corrupt (not a chunk file)"
        if found["fingerprint"] != self.fingerprint:
            return None, f"from another study (fingerprint {found['fingerprint'][:12]}, not {self.fingerprint[:12]})"
        if found["checksum"] != checksum(columns) or "index" not in columns:
            return None, "corrupt (its contents do not match its checksum)"
        expected = np.arange(chunk * self.chunk_size, min((chunk + 1) * self.chunk_size, self.samples))
        if found["chunk"] != str(chunk) or not np.array_equal(columns["index"], expected):
            return None, f"holds the samples of chunk {found['chunk']}, not of chunk {chunk}"
        return columns, None

    def load(self, chunk: int) -> dict | None:
        path = self._path(chunk)
        if not path.exists():
            return None
        columns, problem = self._verified(path, chunk)
        if problem is not None:
            print(f"  {path}: {problem}; recomputing it", file=sys.stderr, flush=True)
        return columns

    def save(self, chunk: int, columns: dict) -> None:
        if self.writer:
            stamps = {"fingerprint": self.fingerprint, "chunk": str(chunk), "checksum": checksum(columns)}
            io.write_npz(self._path(chunk), {**columns, **{k: np.asarray(v) for k, v in stamps.items()}})


def _prepare_directory(out_dir: Path, record: dict, writer: bool) -> None:
    """Check that the study.json there, if any, describes the same study (on every process, so that
    all of them stop together), or write it (the ``writer``)."""
    path = out_dir / "study.json"
    if path.is_file():
        found = _read_record(path, f"--out = {str(out_dir)!r}")
        if found["fingerprint"] != record["fingerprint"]:
            changed = differences(found["settings"], record["settings"])
            raise StudyDirError(
                f"--out = {str(out_dir)!r}: holds a study of another configuration, seed, dtype or platform "
                f"({changed}); choose another directory or delete it"
            )
    elif writer:
        io.write_json(path, record)


class ProgressPrinter:
    """A ``montecarlo`` progress display on stderr (a ``progress.Line``): called with each ChunkDone,
    and (``block``) each BlockDone, it shows the chunk, the block and the samples done, with the
    samples/s and the ETA over the samples simulated since compilation (since the first block, or the
    end of the first simulated chunk, that was reported); ``last`` is the latest ChunkDone (None
    before the first)."""

    def __init__(self, stream=None, clock=time.perf_counter) -> None:
        self.line, self.clock = Line(stream, clock), clock
        self.start: tuple | None = None  # (clock, samples done) at the first report after compilation
        self.loaded = 0  # samples loaded from an earlier run since then
        self.first: float | None = None  # seconds of the first simulated chunk, compilation included
        self.last: montecarlo.ChunkDone | None = None

    def _rate(self, done: int, samples: int) -> str:
        """`` R samples/s  ETA T s`` over the samples simulated since ``start``, or "" before any."""
        if self.start is None or (seconds := self.clock() - self.start[0]) <= 0:
            return ""
        simulated = done - self.start[1] - self.loaded
        if simulated <= 0:
            return ""
        rate = simulated / seconds
        return f"  {rate:.1f} samples/s  ETA {(samples - done) / rate:.0f} s"

    def block(self, done: montecarlo.BlockDone) -> None:
        if self.start is None:
            self.start = (self.clock(), done.done)
        text = f"  chunk {done.chunk + 1}/{done.chunks}  block {done.block + 1}/{done.blocks}"
        self.line.show(text + f"  {done.done}/{done.samples} samples" + self._rate(done.done, done.samples))

    def __call__(self, done: montecarlo.ChunkDone) -> None:
        previous, self.last = self.last, done
        text = f"  chunk {done.chunk + 1}/{done.chunks}  {done.done}/{done.samples} samples"
        if done.loaded:
            text += "  (loaded from an earlier run)"
            if self.start is not None:
                self.loaded += done.done - (previous.done if previous else 0)
        elif self.first is None:
            self.first = done.seconds  # includes compilation
            text += f"  (compiled and ran in {self.first:.1f} s)"
            self.start = self.start or (self.clock(), done.done)
        self.line.show(text + self._rate(done.done, done.samples), last=done.done == done.samples)


def _write_outputs(out_dir: Path, study: montecarlo.Study, title: str, figures: bool) -> None:
    from jaxquad.app import plotting

    columns = study.columns
    io.write_npz(out_dir / "samples.npz", {**columns, "t": study.t})
    io.write_csv(out_dir / "samples.csv", {k: v for k, v in columns.items() if k not in montecarlo.SERIES})
    io.write_json(out_dir / "summary.json", study.summary)
    if figures:
        worst = np.searchsorted(columns["index"], np.asarray(study.summary["worst"]["indices"], columns["index"].dtype))
        plotting.save_study_figures(columns, study.t, worst, out_dir, title)


def fits(plan: StudyPlan, sized_by: tuple | None = None) -> StudyPlan:
    """``plan``, or TooLargeError (``app.memory``) when the study's results would not fit in memory,
    naming the keys ``sized_by`` (the sample count's and the duration's, as the user gives them;
    by default ``montecarlo.samples`` or the option that set it, and ``integration.duration``) that
    reduce them."""
    settings = plan.scenario.montecarlo
    sized_by = sized_by or (plan.scenario.named("montecarlo.samples"), "integration.duration")
    memory.check_fits(
        f"the error series of the study ({settings.samples} samples x {plan.records} records)",
        plan.series_bytes,
        f"use fewer {sized_by[0]}, a larger montecarlo.record_every (now {settings.record_every!r}) or a "
        f"shorter {sized_by[1]}",
    )
    return plan


def open_store(out_dir, plan: StudyPlan) -> ChunkFiles:
    """The chunk store of ``out_dir`` for the study ``plan``: writes ``study.json``, or StudyDirError
    when the one there is of another study."""
    out_dir = Path(out_dir)
    settings = plan.scenario.montecarlo
    record = {
        "fingerprint": plan.fingerprint,
        "samples": settings.samples,
        "seed": settings.seed,
        "chunk_size": settings.chunk_size,
        "dtype": plan.dtype,
        "platform": plan.platform,
        "jaxquad_version": __version__,
        "config": plan.scenario.document(),
        "settings": plan.settings,
    }
    writer = jax.process_index() == 0
    _prepare_directory(out_dir, record, writer)
    return ChunkFiles(out_dir, record["fingerprint"], writer, settings.samples, settings.chunk_size)


def finish(study: montecarlo.Study, name: str, store: ChunkFiles | None, figures: bool) -> montecarlo.Study:
    """The study with the scenario's ``name`` and the fingerprint (if kept in ``store``'s directory)
    in its summary, as JSON values (a statistic without a value, NaN or inf, as ``io.NOT_AVAILABLE``);
    writes the files of the module docstring there."""
    extra = {"scenario": name} if store is None else {"scenario": name, "fingerprint": store.fingerprint}
    study = study._replace(summary=io.available(io.to_jsonable({**extra, **study.summary})))
    if store is not None and store.writer:
        _write_outputs(store.out_dir, study, name, figures)
    return study


def run(
    study: StudyPlan | Scenario,
    out_dir=None,
    dtype=jnp.float64,
    progress=False,
    figures: bool = True,
    blocks_progress=None,
) -> montecarlo.Study:
    """The Monte Carlo study of a StudyPlan (``config.study_plan.plan``), or of a scenario's
    ``[montecarlo]`` section in ``dtype``, kept in ``out_dir`` (module docstring; None keeps
    everything in memory).

    ``progress``: True shows the progress on stderr (a ProgressPrinter, on process 0), a callable is
    called with each ``montecarlo.ChunkDone`` (and ``blocks_progress`` with each ``montecarlo.BlockDone``);
    ``figures`` writes the figures. Raises ScenarioError (bad input), TooLargeError (``fits``) and
    StudyDirError (``out_dir`` holds another study) before anything is compiled. Returns the Study
    with its summary as JSON values (that of ``summary.json``).
    """
    plan = fits(study if isinstance(study, StudyPlan) else study_config.plan(study, dtype))
    store = None if out_dir is None else open_store(out_dir, plan)
    printer = ProgressPrinter() if progress is True and jax.process_index() == 0 else None
    settings = plan.scenario.montecarlo
    result = montecarlo.montecarlo(
        plan.setup,
        plan.dispersions,
        settings.samples,
        settings.seed,
        chunk_size=settings.chunk_size,
        record_every=settings.record_every,
        rank_by=settings.rank_by,
        worst=settings.worst,
        store=store,
        progress=printer if progress is True else progress or None,
        blocks_progress=blocks_progress if printer is None else printer.block,
    )
    return finish(result, plan.scenario.name, store, figures)
