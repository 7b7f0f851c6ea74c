"""Minimax tuning: gains tuned on the training samples and on the worst cases that searches against the
current gains find (``studies.worst_case``), in alternation.

With N training samples, S slots, R rounds and I gain iterations in all (``Settings.iterations``, a
multiple of R), round r = 0 … R − 1 from the gains g_0 (the problem's):

1. **search**: w_r, the worst case of the gains g_r, is what ``worst_case.run`` finds on the search's
   Problem with g_r's tuned gains in both of its set-ups (the flown law scores, the smooth law's
   gradient climbs), with its Settings at seed ``settings.seed + r`` and its Budget;
2. **train**: ``tuning.tune`` from g_r for I/R gain iterations on a batch of N + S samples,
   the N training samples and S slots, slot s flying the worst case w_{s mod (r+1)} (``slotted``): the
   training plant with the searched channels' knots, from the search's initial state, under the
   training law. The loss is the objective's aggregate over the N + S samples, so with the mean the
   worst cases found so far weigh S/(N + S) of it, shared equally among them (those of index below
   S mod (r+1) fly once more).

g_{r+1} is the round's final iterate (``TuningResult.final``: the start with the lowest training loss;
a population method's best candidate). The rounds do not validate: the held-out samples include no
worst case, so the best validated iterate would not be the one the rounds tune for.

The batch keeps its N + S samples in every round, so each round's programs are those of the round
before (retraced; the persistent compilation cache, where it is on, compiles them once). A search's
programs depend on the gains it flies (they are constants of its programs) and compile in each round.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from jaxquad.controllers import gains as gain_paths
from jaxquad.plant import signals
from jaxquad.studies import tuning
from jaxquad.studies import worst_case as wc

__all__ = ["Adversary", "State", "minimax", "searched", "slotted", "with_gains"]


@dataclass(frozen=True)
class Adversary:
    """The alternation (module docstring): ``rounds`` R of a search then I/R gain iterations (0: no
    adversary, plain tuning), and the ``slots`` S of the training batch that the worst cases fly."""

    rounds: int = 0
    slots: int = 16


class State(NamedTuple):
    """Rounds done (NumPy values only: it pickles, and a run resumes from it at a round's end):
    ``params`` (n,) the flat unconstrained gains after the last round; per round, the ``knots`` (C, N)
    of its worst case and its search's record ``searches`` (``round``, ``worst_cost``,
    ``worst_diverged``, ``seconds``: the search's wall clock, compilation included); ``history``, the
    gain iterations' records (``tuning.tune``'s, with ``round``, the iteration counted from the first
    round and the seconds from the run's start, the searches included)."""

    params: np.ndarray
    knots: tuple = ()
    searches: tuple = ()
    history: tuple = ()

    @property
    def rounds(self) -> int:
        return len(self.knots)

    @property
    def seconds(self) -> float:
        """Wall clock of the rounds done [s]."""
        return self.history[-1]["seconds"] if self.history else 0.0


def with_gains(setup, tuned, bounds: tuple):
    """``setup`` (a ``sim.setup.Setup``) with the tuned gains of ``tuned`` (a gains pytree of the same
    law) at the paths of ``bounds``; its other gains kept."""
    gains = setup.gains
    for bound in bounds:
        gains = gain_paths.replace(gains, bound.path, jnp.asarray(gain_paths.get(tuned, bound.path)))
    return setup._replace(gains=gains)


def searched(search: wc.Problem, tuned, bounds: tuple) -> wc.Problem:
    """The search's Problem with the tuned gains of ``tuned`` in its flown and smooth set-ups."""
    return search._replace(
        flown=with_gains(search.flown, tuned, bounds), smooth=with_gains(search.smooth, tuned, bounds)
    )


def _stackable(batched, single):
    """Two leaves made to stack: ``batched`` (B, *a) and ``single`` (*b) equal but for one trailing axis
    where one of them is empty (a signal without a series or knots, ``plant.signals``), which is
    padded with zeros: a series term of amplitude 0 and knots of value 0 add exactly 0."""
    a, b = batched.shape[1:], single.shape
    if a == b:
        return batched, single
    if len(a) != 1 or len(b) != 1 or 0 not in (a[0], b[0]):
        raise tuning.TuneError(
            f"tune.adversary: a worst case's plant has a leaf of shape {b}, the training samples' {a}; "
            "expected the same signals but for an empty series or knots"
        )
    size = max(a[0], b[0])
    return (jnp.pad(batched, ((0, 0), (0, size - a[0]))), jnp.pad(single, (0, size - b[0])))


def _quiet(disturbance, count: int | None = None):
    """A disturbance of ``disturbance``'s signals, each ``signals.silent`` (0 at every t), with a
    leading axis of ``count`` where given."""
    quiet = jax.tree.map(signals.silent, disturbance, is_leaf=lambda node: isinstance(node, signals.Signal))
    return quiet if count is None else jax.tree.map(lambda leaf: jnp.broadcast_to(leaf, (count, *leaf.shape)), quiet)


def _disturbed(plants, plant) -> tuple:
    """``(plants, plant)`` both with a disturbance where one of them has none (a zero one of the
    other's signals, ``_quiet``), so that they stack."""
    if plants.disturbance is None and plant.disturbance is not None:
        count = jax.tree.leaves(plants)[0].shape[0]
        return plants._replace(disturbance=_quiet(plant.disturbance, count)), plant
    if plant.disturbance is None and plants.disturbance is not None:
        first = jax.tree.map(lambda leaf: leaf[0], plants.disturbance)
        return plants, plant._replace(disturbance=_quiet(first))
    return plants, plant


def slotted(train: tuning.Batch, worst: list, x0, slots: int) -> tuning.Batch:
    """The N training samples followed by ``slots`` S samples, slot s flying ``worst[s mod len(worst)]``
    (Plants without a sample axis, all of one shape) from the initial state ``x0``; a zero disturbance
    where one side has none (``_disturbed``) and the leaves padded to stack (``_stackable``)."""
    batch, worst = train.plants, list(worst)
    for i, plant in enumerate(worst):
        batch, worst[i] = _disturbed(train.plants, plant)
    padded = lambda side, plant: jax.tree.map(lambda a, b: _stackable(a, b)[side], batch, plant)
    plants = [padded(1, plant) for plant in worst]
    chosen = [plants[s % len(plants)] for s in range(slots)]
    slot_plants = jax.tree.map(lambda *leaves: jnp.stack(leaves), *chosen)
    slot_x0s = jax.tree.map(lambda leaf: jnp.broadcast_to(leaf, (slots, *jnp.shape(leaf))), x0)
    joined = lambda a, b: jnp.concatenate([a, b.astype(a.dtype)])
    return tuning.Batch(
        jax.tree.map(joined, padded(0, worst[0]), slot_plants), jax.tree.map(joined, train.x0s, slot_x0s)
    )


Searching = Callable[[str, str, wc.State], None]


def _counted(record: dict, r: int, iteration: int, seconds: float) -> dict:
    """A round's gain-iteration ``record`` with its ``round`` (1-based), its iteration and seconds
    counted from the first round."""
    return {
        **record,
        "round": r + 1,
        "iteration": record["iteration"] + iteration,
        "seconds": record["seconds"] + seconds,
    }


def minimax(
    problem: tuning.Problem,
    settings: tuning.Settings,
    search: wc.Problem,
    search_settings: wc.Settings,
    budget: wc.Budget,
    adversary: Adversary,
    dtype,
    *,
    state: State | None = None,
    searching: Searching | None = None,
    progress: Callable | None = None,
    checkpoint: Callable[[State], None] | None = None,
) -> tuple:
    """Tune ``problem``'s gains against its training samples and the worst cases found (module
    docstring); ``(State after the last round, the gains pytree it ends with)``.

    Args:
        problem, settings: the tuning Problem and Settings (each round runs ``settings.iterations /
            adversary.rounds`` iterations, at seed ``settings.seed + r``); the rounds do not validate
            (the held-out samples are scored after the last).
        search, search_settings, budget: the worst-case search's Problem (its gains replaced in each
            round), Settings and Budget; candidates in ``dtype``.
        state: rounds done before (a resumed run); None starts from the problem's gains.
        searching: called as ``searching("round r/R", method, worst_case.State)`` after each
            iteration of a round's search;
        progress: ``tuning.tune``'s, after each gain iteration (its record has ``round`` and the
            iteration and seconds counted from the first round);
        checkpoint: called with the State after each round.
    """
    u0, unravel = ravel_pytree(tuning.to_unconstrained(problem.gains, problem.bounds))
    state = State(np.asarray(u0)) if state is None else state
    gains_of = lambda u: tuning.to_gains(unravel(jnp.asarray(u, u0.dtype)), problem.gains, problem.bounds)
    worst_plant = lambda knots: wc.plant_with(search.box, search.smooth.plant, jnp.asarray(knots, dtype))
    per_round = settings.iterations // adversary.rounds
    for r in range(state.rounds, adversary.rounds):
        gains = gains_of(state.params)
        seeded = dataclasses.replace(search_settings, seed=search_settings.seed + r)
        told = (
            None
            if searching is None
            else lambda method, state, r=r: searching(f"round {r + 1}/{adversary.rounds}", method, state)
        )
        found = wc.run(wc.make(searched(search, gains, problem.bounds), seeded, dtype), budget, progress=told)
        knots = (*state.knots, found.knots())
        searched_record = {
            "round": r + 1,
            "worst_cost": found.cost,
            "worst_diverged": found.diverged,
            "seconds": found.state.seconds,
        }
        offset = (r, r * per_round, state.seconds + found.state.seconds)
        train = slotted(problem.train, [worst_plant(k) for k in knots], search.smooth.x0, adversary.slots)
        result = tuning.tune(
            problem._replace(gains=gains, train=train, validation=None),
            dataclasses.replace(settings, iterations=per_round, seed=settings.seed + r),
            progress=None if progress is None else lambda record, offset=offset: progress(_counted(record, *offset)),
        )
        final = np.asarray(ravel_pytree(result.final.params)[0])
        history = (*state.history, *(_counted(record, *offset) for record in result.history))
        state = State(final, knots, (*state.searches, searched_record), history)
        if checkpoint is not None:
            checkpoint(state)
    return state, gains_of(state.params)
