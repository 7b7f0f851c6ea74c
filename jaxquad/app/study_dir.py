"""A Monte Carlo study of a scenario in a directory: what ``jaxquad montecarlo`` runs.

``run(doc, out_dir)`` builds the scenario (``scenario.build``), its dispersions
(``config.dispersion``) and its ``[montecarlo]`` settings, and runs ``studies.montecarlo`` with the
chunk files of ``out_dir`` as its chunk store. Files in ``out_dir`` (process 0 writes them):

* ``study.json``: the scenario, seed, dtype, N, C and their fingerprint (written first);
* ``chunks/chunk_NNNNNN.npz``: each finished chunk with the fingerprint; a rerun with the same
  directory and study loads them instead of simulating again, and refuses a directory of another study;
* ``samples.npz`` (every column and series) and ``samples.csv`` (the same without the series);
* ``summary.json``: the study's summary (``statistics.summarize``) with the scenario's name and the fingerprint;
* ``envelopes.png``, ``worst.png``, ``metrics.png`` (``plotting.save_study_figures``).
"""

from __future__ import annotations

import copy
import hashlib
import json
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxquad import __version__
from jaxquad.app import io
from jaxquad.config import dispersion
from jaxquad.config import scenario as scenario_lib
from jaxquad.sim.setup import Setup
from jaxquad.studies import montecarlo

__all__ = [
    "ChunkFiles",
    "StudyDirError",
    "fingerprint",
    "finish",
    "open_store",
    "read_study",
    "resolved",
    "run",
    "sample_setup",
]


class StudyDirError(ValueError):
    """A study directory that does not match the requested study; the message is one line."""


def fingerprint(doc: dict, dtype_name: str) -> str:
    """SHA-256 of everything that determines the results: the scenario (less output locations) and dtype."""
    relevant = {k: v for k, v in doc.items() if k != "output"}
    relevant["montecarlo"] = {k: v for k, v in doc["montecarlo"].items() if k != "dir"}
    text = json.dumps({"config": relevant, "dtype": dtype_name}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()


def read_study(study_dir) -> dict:
    """The ``study.json`` of a study directory; StudyDirError when there is none."""
    path = Path(study_dir) / "study.json"
    if not path.is_file():
        raise StudyDirError(f"--study = {str(study_dir)!r}: no study.json there (not a Monte Carlo study directory)")
    return json.loads(path.read_text())


def sample_setup(study: dict, index: int, dtype) -> Setup:
    """The Setup of sample ``index`` of a study (its ``study.json``), built in ``dtype``."""
    doc = study["config"]
    setup = scenario_lib.build(doc, dtype)
    seed = scenario_lib.values(doc, "montecarlo")["seed"]
    return montecarlo.sample_setup(setup, dispersion.dispersions(doc, setup.gains), seed, index)


class ChunkFiles:
    """The chunk store of a study directory (``montecarlo.ChunkStore``): ``chunks/chunk_NNNNNN.npz``
    with the study's fingerprint; only the ``writer`` process saves."""

    def __init__(self, out_dir: Path, fingerprint: str, writer: bool):
        self.out_dir, self.fingerprint, self.writer = out_dir, fingerprint, writer

    def _path(self, chunk: int) -> Path:
        return self.out_dir / "chunks" / f"chunk_{chunk:06d}.npz"

    def load(self, chunk: int) -> dict | None:
        path = self._path(chunk)
        if not path.is_file():
            return None
        with np.load(path, allow_pickle=False) as data:
            columns = {name: data[name] for name in data.files}
        if str(columns.pop("fingerprint")) != self.fingerprint:
            raise StudyDirError(
                f"{path}: this chunk belongs to another study (fingerprint differs); delete the directory "
                "or choose another --out"
            )
        return columns

    def save(self, chunk: int, columns: dict) -> None:
        if self.writer:
            io.write_npz(self._path(chunk), {**columns, "fingerprint": np.asarray(self.fingerprint)})


def _prepare_directory(out_dir: Path, record: dict, writer: bool) -> None:
    """Check that the study.json there, if any, describes the same study (on every process, so that
    all of them stop together), or write it (the ``writer``)."""
    path = out_dir / "study.json"
    if path.is_file():
        found = json.loads(path.read_text()).get("fingerprint")
        if found != record["fingerprint"]:
            raise StudyDirError(
                f"--out = {str(out_dir)!r}: holds a study of another configuration, seed or dtype "
                f"(fingerprint {str(found)[:12]} != {record['fingerprint'][:12]}); choose another "
                "directory or delete it"
            )
    elif writer:
        io.write_json(path, record)


class _ProgressPrinter:
    """A ``montecarlo`` progress callback: one line per chunk on stderr with the samples done, and
    samples/s with the ETA once a compiled chunk has run."""

    def __init__(self):
        self.first, self.done, self.simulated, self.seconds = None, 0, 0, 0.0

    def __call__(self, done: montecarlo.ChunkDone) -> None:
        count, self.done = done.done - self.done, done.done
        text = f"  chunk {done.chunk + 1}/{done.chunks}  {done.done}/{done.samples} samples"
        if done.loaded:
            text += "  (loaded from an earlier run)"
        elif self.first is None:
            self.first = done.seconds  # includes compilation
            text += f"  (compiled and ran in {self.first:.1f} s)"
        else:
            self.simulated, self.seconds = self.simulated + count, self.seconds + done.seconds
            rate = self.simulated / self.seconds
            text += f"  {rate:.1f} samples/s  ETA {(done.samples - done.done) / rate:.0f} s"
        print(text, file=sys.stderr, flush=True)


def _write_outputs(out_dir: Path, study: montecarlo.Study, title: str, figures: bool) -> None:
    from jaxquad.app import plotting

    columns = study.columns
    io.write_npz(out_dir / "samples.npz", {**columns, "t": study.t})
    io.write_csv(out_dir / "samples.csv", {k: v for k, v in columns.items() if k not in montecarlo.SERIES})
    io.write_json(out_dir / "summary.json", study.summary)
    if figures:
        worst = np.searchsorted(columns["index"], np.asarray(study.summary["worst"]["indices"], columns["index"].dtype))
        plotting.save_study_figures(columns, study.t, worst, out_dir, title)


def resolved(doc: dict, dtype) -> tuple:
    """``(doc, setup, settings)``: the validated scenario with its effective chunk size, its Setup
    and its ``[montecarlo]`` values; a study argument not accepted is a ScenarioError naming its key."""
    scenario_lib.validate(doc)
    doc = copy.deepcopy(doc)
    settings = scenario_lib.values(doc, "montecarlo")
    setup = scenario_lib.build(doc, dtype)
    try:
        settings["chunk_size"] = montecarlo.chunk_size_for(settings["samples"], settings["chunk_size"])
        montecarlo.record_steps(setup.config, settings["record_every"])
    except montecarlo.StudyError as err:
        raise scenario_lib.ScenarioError(f"montecarlo.{err}") from None
    doc.setdefault("montecarlo", {})["chunk_size"] = settings["chunk_size"]
    return doc, setup, settings


def open_store(out_dir, doc: dict, dtype_name: str) -> ChunkFiles:
    """The chunk store of ``out_dir`` for the resolved scenario ``doc`` (``resolved``): writes
    ``study.json``, or StudyDirError when the one there is of another study."""
    out_dir = Path(out_dir)
    settings = scenario_lib.values(doc, "montecarlo")
    record = {
        "fingerprint": fingerprint(doc, dtype_name),
        "samples": settings["samples"],
        "seed": settings["seed"],
        "chunk_size": settings["chunk_size"],
        "dtype": dtype_name,
        "jaxquad_version": __version__,
        "config": doc,
    }
    writer = jax.process_index() == 0
    _prepare_directory(out_dir, record, writer)
    return ChunkFiles(out_dir, record["fingerprint"], writer)


def finish(study: montecarlo.Study, doc: dict, store: ChunkFiles | None, figures: bool) -> montecarlo.Study:
    """The study with the scenario's name and the fingerprint (if kept in ``store``'s directory)
    in its summary, as JSON values; writes the files of the module docstring there."""
    name = doc.get("name", "paper")
    extra = {"scenario": name} if store is None else {"scenario": name, "fingerprint": store.fingerprint}
    study = study._replace(summary=io.to_jsonable({**extra, **study.summary}))
    if store is not None and store.writer:
        _write_outputs(store.out_dir, study, f"({name}, N = {len(study.columns['index'])})", figures)
    return study


def run(doc: dict, out_dir=None, dtype=jnp.float64, progress: bool = False, figures: bool = True) -> montecarlo.Study:
    """The Monte Carlo study of a scenario (its ``[montecarlo]`` section), kept in ``out_dir``
    (module docstring; None keeps everything in memory).

    ``progress`` prints one line per chunk on stderr (process 0); ``figures`` writes the figures. Raises
    ScenarioError (bad input) and StudyDirError (``out_dir`` holds another study) before anything
    is compiled. Returns the Study with its summary as JSON values (that of ``summary.json``).
    """
    doc, setup, settings = resolved(doc, dtype)
    store = None if out_dir is None else open_store(out_dir, doc, jnp.dtype(dtype).name)
    study = montecarlo.montecarlo(
        setup,
        dispersion.dispersions(doc, setup.gains),
        settings["samples"],
        settings["seed"],
        chunk_size=settings["chunk_size"],
        record_every=settings["record_every"],
        rank_by=settings["rank_by"],
        worst=settings["worst"],
        store=store,
        progress=_ProgressPrinter() if progress and jax.process_index() == 0 else None,
    )
    return finish(study, doc, store, figures)
