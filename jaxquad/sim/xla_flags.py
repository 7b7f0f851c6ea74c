"""Process-wide XLA:CPU settings under which a rollout runs at this machine's speed.

A rollout is one ``lax.scan`` over 10⁴–10⁵ small steps. XLA:CPU's defaults cost it twice:

* **Launches.** By default each step runs as a sequence of separately launched kernels (thunks),
  so a single sample is launch-bound. Raising the *small while loop* threshold compiles a time loop
  whose buffers stay below it into one kernel:

      xla_cpu_small_while_loop_byte_threshold = 2²⁰ (1 MiB: one sample, the tuning objective's 64
      samples, and a block of ``sim.blocks`` (128 float32 or 64 float64 lanes) of the default
      scenario)

  A whole batch in one ``vmap`` keeps XLA's separate kernels, which vectorise across it: hoisted
  into one kernel, its arrays would no longer fit the cache. Monte Carlo and ``Simulator.run_batch``
  therefore run blocks small enough to be hoisted.
* **Recomputation.** XLA:CPU fuses a producer into each of its consumers by duplicating it, so a
  value that the plant, both control loops and the metrics use is computed once per consuming
  fusion: a step's HLO holds about 4.3× the multiplications and 5× the sines of the traced step.
  *Multi-output fusion* lets one fusion hand a value to several consumers instead:

      xla_cpu_use_multi_output_fusion = true

  after which the compiled step holds each operation of the traced step once.

``docs/performance.md`` times a run and a batch under each option (``benchmarks/simulate.py``).

The options are XLA *backend extra options*, which
jaxlib does not accept per compilation (``jax.jit(..., compiler_options=...)`` refuses map-valued
options), so they go into the ``XLA_FLAGS`` environment variable, which XLA reads once, when JAX
starts its first backend. ``configure()`` adds them there, keeping every flag the user set (a value
the user gave for the same option wins); the CLI and the benchmarks call it before any computation,
and a notebook or script does the same::

    from jaxquad.sim import xla_flags
    xla_flags.configure()   # before the first JAX computation of the process

They change how the loop is compiled, not what it computes, yet the code generated rounds
differently in the last bit (the metrics of ``tests/test_stored_metrics.py`` agree to about 1e-15
relative, not bit for bit). A result is reproducible bit for bit under the same options, which is
why a Monte Carlo study records ``options()`` in its fingerprint.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Mapping, MutableMapping

__all__ = ["BACKEND_OPTIONS", "BackendStartedError", "configure", "in_force", "options", "replaced_options"]

BACKEND_OPTIONS = {"xla_cpu_small_while_loop_byte_threshold": str(2**20), "xla_cpu_use_multi_output_fusion": "true"}
_EXTRA = "--xla_backend_extra_options="


class BackendStartedError(RuntimeError):
    """``configure()`` was called after JAX started a backend, which has read ``XLA_FLAGS`` already."""


def _backend_started() -> bool:
    if "jax" not in sys.modules:  # not imported, so not started (and importing it here would take seconds)
        return False
    from jax._src import xla_bridge  # JAX has no public query for this

    return xla_bridge.backends_are_initialized()


def _extra_options(flags: str) -> dict[str, str]:
    """The ``key=value`` pairs of the last ``--xla_backend_extra_options`` flag in ``flags``."""
    found = [f[len(_EXTRA) :] for f in flags.split() if f.startswith(_EXTRA)]
    if not found:
        return {}
    pairs = (item.partition("=") for item in found[-1].split(",") if item)
    return {key: value for key, _, value in pairs}


def replaced_options(flags: str, options: Mapping[str, str]) -> str:
    """``flags`` (an ``XLA_FLAGS`` value) with its backend extra options replaced by ``options``
    (the flag left out when ``options`` is empty)."""
    kept = [f for f in flags.split() if not f.startswith(_EXTRA)]
    pairs = ",".join(f"{key}={value}" for key, value in options.items())
    return " ".join([*kept, _EXTRA + pairs] if pairs else kept)


def with_options(flags: str) -> str:
    """``flags`` (an ``XLA_FLAGS`` value) with ``BACKEND_OPTIONS`` merged into its backend extra options;
    an option that ``flags`` sets already keeps its value."""
    return replaced_options(flags, {**BACKEND_OPTIONS, **_extra_options(flags)})


def configure(environ: MutableMapping[str, str] = os.environ) -> None:
    """Merge ``BACKEND_OPTIONS`` into ``environ["XLA_FLAGS"]`` (module docstring).

    Raises:
        BackendStartedError: JAX has started a backend in this process, so the flags would not act
            (restart the kernel or process and call this first).
    """
    flags = environ.get("XLA_FLAGS", "")
    if all(_extra_options(flags).get(k) is not None for k in BACKEND_OPTIONS):
        return
    if environ is os.environ and _backend_started():
        raise BackendStartedError(
            "jaxquad.sim.xla_flags.configure(): JAX has started already and read XLA_FLAGS; "
            "call it before the first JAX computation (restart the kernel or process)"
        )
    environ["XLA_FLAGS"] = with_options(flags)


def options() -> dict[str, str]:
    """Those of ``BACKEND_OPTIONS``'s keys that this process's ``XLA_FLAGS`` sets, with their values
    (XLA reads the variable once, at the start, and refuses unknown options): what of the flags
    changes a result's bits."""
    found = _extra_options(os.environ.get("XLA_FLAGS", ""))
    return {key: found[key] for key in BACKEND_OPTIONS if key in found}


def in_force() -> bool:
    """True when this process's JAX backend runs (or, not started yet, will run) with ``BACKEND_OPTIONS``."""
    return options() == BACKEND_OPTIONS
