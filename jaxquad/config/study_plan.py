"""A Scenario's Monte Carlo study as typed values: what ``app.study_dir`` runs and records.

``plan`` resolves the study of a Scenario's ``[montecarlo]`` section once: the effective chunk
size (``studies.montecarlo.chunk_size_for``), the records of each sample's error series
(``record_steps``), the Setup (``build``), the dispersions
(``dispersion``) and the study's settings and fingerprint (``identity``: the scenario, the dtype and
the platform, which change its bits). A study argument not accepted is a ScenarioError naming its
key; nothing is compiled.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxquad.config import dispersion, identity
from jaxquad.config import scenario as scenario_lib
from jaxquad.config.build import sim_config
from jaxquad.config.keys import ScenarioError
from jaxquad.config.typed import Scenario
from jaxquad.sim import xla_flags
from jaxquad.sim.setup import Setup
from jaxquad.studies import montecarlo

__all__ = ["StudyPlan", "plan", "platform", "sample_setup"]


def platform() -> dict:
    """What of this process changes a study's bits: the device count (a chunk is sharded over the
    devices) and the options of ``sim.xla_flags`` that XLA runs with (the CLI's; they change the last bits)."""
    return {"devices": jax.device_count(), "xla_flags": xla_flags.options()}


class StudyPlan(NamedTuple):
    """A resolved study: its ``scenario`` (with the effective ``montecarlo.chunk_size``), ``setup``,
    ``dispersions``, the ``records`` of each sample's error series, its ``dtype`` name, the
    ``platform`` it runs on, and its ``settings`` and ``fingerprint`` (``identity``)."""

    scenario: Scenario
    setup: Setup
    dispersions: tuple
    records: int
    dtype: str
    platform: dict
    settings: dict

    @property
    def fingerprint(self) -> str:
        """The study's fingerprint (``identity.fingerprint`` of its settings)."""
        return identity.fingerprint(self.settings)

    @property
    def series_bytes(self) -> int:
        """Bytes of the error series of all samples (``montecarlo.SERIES``), which the study keeps."""
        samples = self.scenario.montecarlo.samples
        return samples * self.records * len(montecarlo.SERIES) * jnp.dtype(self.dtype).itemsize


def plan(scenario: Scenario, dtype) -> StudyPlan:
    """The StudyPlan of ``scenario`` in ``dtype`` (module docstring)."""
    settings, config = scenario.montecarlo, sim_config(scenario)
    named = lambda key: scenario.named(f"montecarlo.{key}")
    try:
        chunk_size = montecarlo.chunk_size_for(
            settings.samples, settings.chunk_size, (named("samples"), named("chunk_size"))
        )
        steps = montecarlo.record_steps(config, settings.record_every, named("record_every"))
    except montecarlo.StudyError as err:
        raise ScenarioError(str(err)) from None
    scenario = scenario.with_({"montecarlo.chunk_size": chunk_size})
    name, here = jnp.dtype(dtype).name, platform()
    study_settings = identity.settings(scenario, dtype=name, **here)
    setup = scenario_lib.build(scenario, dtype)
    return StudyPlan(
        scenario,
        setup,
        dispersion.dispersions(scenario, setup.gains),
        config.n_steps // steps + 1,
        name,
        here,
        study_settings,
    )


def sample_setup(scenario: Scenario, setup: Setup, index: int) -> Setup:
    """The Setup of sample ``index`` of the study of ``scenario`` (its ``study.json``'s), whose nominal
    Setup is ``setup``."""
    dispersions = dispersion.dispersions(scenario, setup.gains)
    return montecarlo.sample_setup(setup, dispersions, scenario.montecarlo.seed, index)
