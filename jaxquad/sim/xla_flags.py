"""Process-wide XLA:CPU settings under which a rollout runs at this machine's speed.

A rollout is one ``lax.scan`` over 10⁴–10⁵ small steps. By default XLA:CPU runs each step as a
sequence of separately launched kernels (thunks), so a single sample is launch-bound. Raising
XLA:CPU's *small while loop* threshold compiles a time loop whose buffers stay below it into one
kernel:

    xla_cpu_small_while_loop_byte_threshold = 2¹⁸ (256 KiB: one sample, or a batch of up to about 16
    samples in float32, 8 in float64)

On the 2-core machine of ``docs/performance.md`` (jax and jaxlib 0.10.2) this makes the default 100 s
run about 10× faster (``benchmarks/simulate.py``). Larger batches keep XLA's own kernels, which
vectorise across the batch: hoisted into one kernel, a batch of 1024 ran at 0.54× the speed and
compiled 2× slower.

The option is an XLA *backend extra option*, which
jaxlib does not accept per compilation (``jax.jit(..., compiler_options=...)`` refuses map-valued
options), so it goes into the ``XLA_FLAGS`` environment variable, which XLA reads once, when JAX
starts its first backend. ``configure()`` adds it there, keeping every flag the user set (a value
the user gave for the same option wins); the CLI and the benchmarks call it before any computation,
and a notebook or script does the same::

    from jaxquad.sim import xla_flags
    xla_flags.configure()   # before the first JAX computation of the process

It changes how the loop is compiled, not what it computes, yet the code generated for one kernel
rounds differently in the last bit (the metrics of ``tests/test_stored_metrics.py`` agree to about
1e-15 relative, not bit for bit). A result is reproducible bit for bit under the same flags, which is
why a Monte Carlo study records ``in_force()`` in its fingerprint.
"""

from __future__ import annotations

import os
import sys
from collections.abc import MutableMapping

__all__ = ["BACKEND_OPTIONS", "BackendStartedError", "configure", "in_force"]

BACKEND_OPTIONS = {"xla_cpu_small_while_loop_byte_threshold": str(2**18)}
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


def with_options(flags: str) -> str:
    """``flags`` (an ``XLA_FLAGS`` value) with ``BACKEND_OPTIONS`` merged into its backend extra options;
    an option that ``flags`` sets already keeps its value."""
    options = {**BACKEND_OPTIONS, **_extra_options(flags)}
    kept = [f for f in flags.split() if not f.startswith(_EXTRA)]
    merged = _EXTRA + ",".join(f"{key}={value}" for key, value in options.items())
    return " ".join([*kept, merged])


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


def in_force() -> bool:
    """True when this process's JAX backend runs (or, not started yet, will run) with ``BACKEND_OPTIONS``:
    they are in ``XLA_FLAGS`` (XLA reads the variable once, at the start, and refuses unknown options)."""
    options = _extra_options(os.environ.get("XLA_FLAGS", ""))
    return all(options.get(key) == value for key, value in BACKEND_OPTIONS.items())
