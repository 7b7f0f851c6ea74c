"""Monte Carlo studies: N closed-loop samples in fixed-size chunks, sharded over devices.

``montecarlo(setup, dispersions, samples, seed)`` draws the dispersed parameters of every sample
(``jaxquad.studies.sampling``) and simulates it with metrics and a coarse error series. Chunk ``c``
holds samples ``c·C … c·C + C − 1`` (C = chunk size); the last one is padded to C with samples
beyond N, which are simulated and dropped, so every chunk reuses one compiled function and memory
is bounded for any N. A chunk's sample axis is sharded over a 1-D mesh of all devices
(``NamedSharding``; C is a multiple of the device count D). Each device runs its C/D samples as a
``lax.map`` over blocks of up to 128 float32 (64 float64) lanes, each block one ``vmap`` of the
rollout (``blocks.batched``) over the leaves of gains, plant and x0 that differ between samples
(the axes tree ``sampling.axes``); the others enter once, unbatched, so that what depends on them
alone (a reference gain's products, an undispersed signal's sine) is computed once per step for the
block rather than once per lane (``jaxquad.sim.blocks``). Across hosts, call
``jax.distributed.initialize()`` first: every process draws the whole chunk and feeds its own devices.

Per sample: the drawn parameters, every field of ``metrics.Metrics``, and two series at
``t_r = r · record_every``: ``pos_err_series`` ‖p − p_d‖ [m] and ``att_err_deg_series`` the attitude
error [deg] (NaN after a divergence).

Progress: ``progress`` gets a ``ChunkDone`` after each chunk, and ``blocks_progress`` a ``BlockDone``
as the devices reach each block of a chunk whose blocks are long enough to pay for the host call
(``REPORT_SAMPLE_STEPS``), so that a study of one chunk shows its progress too; the bits are the
same with or without the calls.

A ``ChunkStore`` (``load``/``save`` of a chunk's columns) lets a caller keep finished chunks: a
chunk the store holds is loaded instead of simulated, so a resumed study is bitwise equal to an
uninterrupted one (``jaxquad.app.study_dir`` keeps them in a directory). The compiled chunk rollout
is cached by jit on its static arguments, the controller, the ``SimConfig``, D, the block's lanes
and the axes tree: studies of one Setup and chunk size with other seeds or sample counts, or
other distributions of the same parameters, reuse it.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import NamedTuple, Protocol

import jax
import jax.numpy as jnp
import numpy as np
from jax.experimental import multihost_utils
from jax.sharding import Mesh, NamedSharding, PartitionSpec

from jaxquad.sim import blocks
from jaxquad.sim import metrics as metrics_lib
from jaxquad.sim.rollout import SimConfig, rollout
from jaxquad.sim.setup import Setup
from jaxquad.studies import sampling, seeds, statistics

__all__ = [
    "SERIES",
    "BlockDone",
    "ChunkDone",
    "ChunkStore",
    "Study",
    "StudyError",
    "chunk_size_for",
    "montecarlo",
    "record_steps",
    "sample_setup",
]

SERIES = ("pos_err_series", "att_err_deg_series")


class StudyError(ValueError):
    """An argument of a study that is not accepted; the message is one line naming it."""


class Study(NamedTuple):
    """Result of ``montecarlo``.

    Attributes:
        columns: ``{name: (N, ...) array}``: ``index``, the drawn parameters, every metric and the series.
        t: (R,) the series' times [s].
        summary: ``statistics.summarize`` of the columns with ``dtype``, ``seed``, ``chunk_size``,
            ``parameters`` (the dispersions' names) and ``units`` (each metric's, ``metrics.units``).
    """

    columns: dict
    t: np.ndarray
    summary: dict


class ChunkDone(NamedTuple):
    """Progress after one chunk: ``chunk`` (0-based) of ``chunks``, samples ``done`` of ``samples``,
    ``loaded`` from the store or simulated in ``seconds`` [s] (the first simulated one includes compilation)."""

    chunk: int
    chunks: int
    done: int
    samples: int
    loaded: bool
    seconds: float


class BlockDone(NamedTuple):
    """Progress inside chunk ``chunk`` (0-based) of ``chunks``: its devices are at their block
    ``block`` of ``blocks`` (``blocks.in_blocks``), so the study's samples before ``done`` (of
    ``samples``) are done, those of the chunk's earlier blocks included."""

    chunk: int
    chunks: int
    block: int
    blocks: int
    done: int
    samples: int


# The fewest sample-steps of a block (its lanes times the run's steps) at which the chunk rollout
# reports each block (``BlockDone``). A report is a host call from the compiled loop, a fixed cost per
# block that a block of this size makes negligible (docs/performance.md); a chunk of smaller blocks
# is over before its progress would show.
REPORT_SAMPLE_STEPS = 2**18


class _BlockListener:
    """Where the block callback of the chunk rollout (``_block_reached``) goes: the ``BlockDone``
    callback of the chunk being simulated, set by ``_Chunks.run`` while it runs. The compiled rollout
    calls one fixed function, so that a study's callback does not make jit compile it again."""

    current: Callable[[int], None] | None = None


def _block_reached(index) -> None:
    if (listener := _BlockListener.current) is not None:
        listener(int(index))


class ChunkStore(Protocol):
    """Where a study keeps its finished chunks."""

    def load(self, chunk: int) -> dict | None:
        """The columns of chunk ``chunk`` if stored, else None."""

    def save(self, chunk: int, columns: dict) -> None:
        """Keep the columns of chunk ``chunk``."""


def _integer(name: str, value, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise StudyError(f"{name} = {value!r}: expected an integer >= {low}")
    return int(value)


def chunk_size_for(samples: int, chunk_size: int, names: tuple = ("samples", "chunk_size")) -> int:
    """The chunk size C of a study: ``chunk_size``, at most N rounded up to the device count;
    StudyError (naming the arguments ``names``) unless ``chunk_size`` is a positive multiple of the
    device count."""
    devices = jax.device_count()
    if _integer(names[1], chunk_size, 1) % devices:
        raise StudyError(f"{names[1]} = {chunk_size!r}: expected a multiple of the {devices} devices")
    return min(chunk_size, -(-_integer(names[0], samples, 1) // devices) * devices)


def record_steps(config: SimConfig, record_every: float, name: str = "record_every") -> int:
    """Steps between two records of the series; StudyError (naming the argument ``name``) unless
    ``record_every`` [s] is a multiple of the step that divides the duration."""
    steps = record_every / config.step
    if (
        not math.isfinite(steps)
        or abs(steps - round(steps)) > 1e-6
        or round(steps) < 1
        or config.n_steps % round(steps)
    ):
        raise StudyError(
            f"{name} = {record_every!r}: expected a multiple of the step {config.step:g} s that "
            f"divides the duration {config.duration:g} s"
        )
    return int(round(steps))


def _check_seed(seed) -> None:
    if (problem := seeds.problem("seed", seed)) is not None:
        raise StudyError(problem)


def _check(dispersions: tuple, seed: int, rank_by: str, worst: int) -> None:
    """StudyError for a seed, ranking or dispersion list that is not accepted."""
    _check_seed(seed)
    _integer("worst", worst, 1)
    ranked = metrics_lib.scalar_fields()
    if rank_by not in ranked:
        raise StudyError(f"rank_by = {rank_by!r}: expected one of {', '.join(ranked)}")
    names = [d.name for d in dispersions]
    if not all(isinstance(d, sampling.Dispersion) for d in dispersions) or len(set(names)) != len(names):
        raise StudyError(f"dispersions = {names!r}: expected sampling.Dispersion objects with distinct names")


def _everywhere(held: bool) -> bool:
    """True when ``held`` is true on every process (one host: ``held``), so that all processes load a
    chunk or all simulate it, even when their views of the store differ."""
    if jax.process_count() == 1:
        return held
    return bool(np.all(multihost_utils.process_allgather(np.asarray(held))))


def sample_setup(setup: Setup, dispersions: tuple, seed: int, index: int) -> Setup:
    """``setup`` with the gains, plant and x0 of sample ``index`` of the study (``seed``, ``dispersions``)."""
    _check_seed(seed)
    nominal = sampling.Sample(setup.gains, setup.plant, setup.x0)
    batch, _ = sampling.draw(jax.random.key(seed), dispersions, nominal, np.asarray([index]), setup.config.duration)
    one = jax.tree.map(lambda leaf: leaf[0], batch)
    return setup._replace(gains=one.gains, plant=one.plant, x0=one.x0)


def _simulate(controller, config: SimConfig, devices: int, block: int, axes, report: bool, indices, sample, reference):
    """A batch's metrics and its two series (module docstring); ``report``: each block calls
    ``_block_reached`` with its index (which changes no value).

    ``sample`` is the batch's Sample with a leading axis on the leaves that the axes tree ``axes``
    (``sampling.axes``) marks 0 and none on the others; ``indices``, the sample indices, give the batch
    its axis when nothing varies. The batch is split into ``devices`` shares, each run in blocks of
    ``block`` lanes (``blocks.batched``).
    """

    def one(index, sample, reference):
        return rollout(controller, config, sample.gains, sample.plant, reference, sample.x0)

    run = blocks.batched(one, (0, axes, None), devices, block, _block_reached if report else None)
    result = run(indices, sample, reference)
    traj = result.trajectory
    assert traj is not None  # config.log_every > 0: the records of the series
    return result.metrics, (jnp.linalg.norm(traj.pos - traj.pos_des, axis=-1), jnp.rad2deg(traj.att_err))


_simulate_jit = jax.jit(_simulate, static_argnums=(0, 1, 2, 3, 4, 5))


class _Chunks:
    """Draws and simulates the chunks of a study, sharded over a 1-D mesh of all devices."""

    def __init__(self, setup: Setup, dispersions: tuple, seed: int, size: int, steps: int):
        self.size = size
        self.setup = setup
        self.config = dataclasses.replace(setup.config, log_every=steps)
        self.nominal = sampling.Sample(setup.gains, setup.plant, setup.x0)
        self.axes = sampling.axes(dispersions, self.nominal, setup.config.duration)
        self.shared: list | None = None  # the leaves of axis None, on the devices (``run``)
        self.key = jax.random.key(seed)
        self.dispersions = dispersions
        mesh = Mesh(np.asarray(jax.devices()), ("sample",))
        self.sharded = NamedSharding(mesh, PartitionSpec("sample"))
        self.replicated = NamedSharding(mesh, PartitionSpec())
        self.devices = mesh.size
        self.reference = jax.device_put(setup.reference, self.replicated)  # every chunk's, put there once
        itemsize = jnp.dtype(setup.x0.pos.x.dtype).itemsize
        self.block = blocks.block_lanes(size // mesh.size, itemsize)  # lanes of a block of a device's share
        # Fixed by the study alone, so that every process runs the same program (listener or not).
        self.report = self.block * self.config.n_steps >= REPORT_SAMPLE_STEPS

    def reporter(self, chunk: int, chunks: int, samples: int, progress: Callable[[BlockDone], None] | None):
        """The ``run`` callback of chunk ``chunk`` of ``chunks`` (of a study of ``samples``) that calls
        ``progress`` with a ``BlockDone``; None without ``progress``."""
        if progress is None:
            return None
        blocks_per_device, lanes = self.size // (self.devices * self.block), self.devices * self.block
        done = lambda b: min(chunk * self.size + b * lanes, samples)
        return lambda b: progress(BlockDone(chunk, chunks, b, blocks_per_device, done(b), samples))

    def _global(self, array):
        """A host array as one global array sharded on its leading (sample) axis; each process
        supplies the shards of its own devices."""
        array = np.asarray(array)
        return jax.make_array_from_callback(array.shape, self.sharded, lambda index: array[index])

    def run(self, chunk: int, n_samples: int, report: Callable[[int], None] | None = None) -> dict:
        """Columns of chunk ``chunk`` (padding dropped): index, drawn values, metrics, series;
        ``report(b)`` is called as the devices reach their block b, where the study's blocks report
        (``self.report``: ``REPORT_SAMPLE_STEPS``)."""
        indices = chunk * self.size + np.arange(self.size)
        duration = self.setup.config.duration
        batch, drawn = sampling.draw_jit(self.key, self.dispersions, self.nominal, indices, duration)
        leaves, tree = jax.tree.flatten(batch)
        axes = blocks.leaf_axes(self.axes, batch)
        if self.shared is None:  # the same in every chunk (sampling.axes): put on the devices once
            shared = jax.device_get([leaf[0] for leaf, axis in zip(leaves, axes) if axis is None])
            self.shared = jax.device_put(shared, self.replicated)
        # Only the varying leaves to the host, then to their devices.
        varied = iter(
            [self._global(leaf) for leaf in jax.device_get([leaf for leaf, axis in zip(leaves, axes) if axis == 0])]
        )
        shared_leaves = iter(self.shared)
        sample = jax.tree.unflatten(tree, [next(varied) if axis == 0 else next(shared_leaves) for axis in axes])
        _BlockListener.current = report
        try:
            out = _simulate_jit(
                self.setup.controller,
                self.config,
                self.devices,
                self.block,
                self.axes,
                self.report,
                self._global(indices.astype(np.uint32)),
                sample,
                self.reference,
            )
            metrics, (pos_err, att_err) = multihost_utils.process_allgather(out, tiled=True)
        finally:
            _BlockListener.current = None
        keep = indices < n_samples
        columns = {"index": indices[keep]}
        drawn_names = [d.name for d in self.dispersions] + [n for n in (sampling.ATTITUDE_AXIS,) if n in drawn]
        columns.update({name: np.asarray(drawn[name])[keep] for name in drawn_names})
        columns.update({name: value[keep] for name, value in metrics_lib.named_arrays(metrics).items()})
        columns.update({SERIES[0]: pos_err[keep], SERIES[1]: att_err[keep]})
        return columns


def montecarlo(
    setup: Setup,
    dispersions: tuple,
    samples: int,
    seed: int,
    *,
    chunk_size: int = 1024,
    record_every: float = 0.5,
    rank_by: str = "pos_rms_window",
    worst: int = 5,
    store: ChunkStore | None = None,
    progress: Callable[[ChunkDone], None] | None = None,
    blocks_progress: Callable[[BlockDone], None] | None = None,
) -> Study:
    """Run a Monte Carlo study of ``setup`` (module docstring).

    Args:
        setup: the nominal closed loop; its ``config.log_every`` is replaced by the record interval.
        dispersions: tuple of ``sampling.Dispersion`` (distinct names).
        samples: number of samples N.
        seed: PRNG seed, an integer in [0, 2**32 - 1] (``seeds``); sample i is drawn from
            ``fold_in(key(seed), i)``.
        chunk_size: samples per compiled batch, a multiple of ``jax.device_count()`` (``chunk_size_for``).
        record_every: interval of the error series [s] (``record_steps``).
        rank_by: the metric that ranks the ``worst`` samples of the summary (a vector one by its norm).
        worst: number of worst samples in the summary.
        store: keeps finished chunks and gives back those of an earlier run (``ChunkStore``).
        progress: called with a ``ChunkDone`` after every chunk.
        blocks_progress: called with a ``BlockDone`` as a simulated chunk's devices reach each of their
            blocks, where a block holds ``REPORT_SAMPLE_STEPS`` or more (so that a study of one chunk
            shows its progress too); the results are the same bits with or without.

    StudyError (naming the argument) before anything is compiled for an argument not accepted.
    """
    _check(dispersions, seed, rank_by, worst)
    size = chunk_size_for(samples, chunk_size)
    steps = record_steps(setup.config, record_every)
    n_chunks = -(-samples // size)
    chunks = _Chunks(setup, dispersions, seed, size, steps)
    parts: list[dict] = []
    done = 0
    for chunk in range(n_chunks):
        stored = None if store is None else store.load(chunk)
        if not _everywhere(stored is not None):
            stored = None  # a process lacks it: every process simulates it
        loaded, seconds = stored is not None, 0.0
        if stored is None:
            tic = time.perf_counter()
            columns = chunks.run(chunk, samples, chunks.reporter(chunk, n_chunks, samples, blocks_progress))
            seconds = time.perf_counter() - tic
            if store is not None:
                store.save(chunk, columns)
        else:
            columns = stored
        parts.append(columns)
        done += len(columns["index"])
        if progress is not None:
            progress(ChunkDone(chunk, n_chunks, done, samples, loaded, seconds))

    columns = {name: np.concatenate([part[name] for part in parts]) for name in parts[0]}
    t = np.arange(columns[SERIES[0]].shape[1]) * steps * setup.config.step
    statistics_of = statistics.summarize(columns, rank_by, worst)
    units = metrics_lib.units(setup.controller.init(setup.gains))
    summary = {
        "dtype": jnp.dtype(setup.x0.pos.x.dtype).name,
        "seed": seed,
        "chunk_size": size,
        "parameters": [d.name for d in dispersions],
        **statistics_of,
        "units": {name: units[name] for name in statistics_of["metrics"]},
    }
    return Study(columns, t, summary)
