"""Traced programs kept on disk, so that a command's second run neither traces nor compiles them.

The persistent compilation cache (``compile_cache``) keeps what XLA compiles, but JAX still traces
and lowers every jitted function before it can look a program up, and a worst-case search's gradient
program takes some 10 s to trace (a closed loop under ``vmap``, ``grad`` and a per-step
``checkpoint``). ``programs(folder, key)`` gives the ``jit(fun, name)`` that ``studies.worst_case``
compiles with: the first call of each program with new argument shapes exports it
(``jax.export``: the traced and lowered StableHLO, its constants included) into
``folder/<digest>.exported``, written atomically; a later run with the same digest deserialises it
and compiles that, which the compilation cache answers. The digest covers all a program depends on:
``key`` (the caller's: the run's settings, which determine the constants baked in), the program's
``name``, its arguments' tree, shapes and dtypes, the source of the ``jaxquad`` package, and the
versions of JAX and jaxlib. A file that cannot be read is traced afresh and written again.

Serialising needs the ``flatbuffers`` package (a dependency of ``jax.export``'s format).
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
from collections.abc import Callable
from pathlib import Path

import jax
import jaxlib

from jaxquad.app import io
from jaxquad.app.failures import WriteError

__all__ = ["SUFFIX", "programs", "source_digest"]

SUFFIX = ".exported"


@functools.cache
def source_digest() -> str:
    """SHA-256 of the ``jaxquad`` package's Python source (a changed law is another program)."""
    import jaxquad

    digest = hashlib.sha256()
    root = Path(jaxquad.__file__).parent
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def _digest(key: str, name: str, args) -> str:
    leaves, tree = jax.tree.flatten(args)
    shapes = [(tuple(jax.numpy.shape(leaf)), str(jax.numpy.result_type(leaf))) for leaf in leaves]
    text = repr((key, name, str(tree), shapes, source_digest(), jax.__version__, jaxlib.__version__))
    return hashlib.sha256(text.encode()).hexdigest()[:32]


def _load(path: Path):
    try:
        return jax.export.deserialize(bytearray(path.read_bytes()))
    except Exception:  # a truncated or foreign file: traced afresh (module docstring)
        return None


def programs(folder: Path | None, key: str) -> Callable[[Callable, str], Callable]:
    """The ``jit(fun, name)`` of the module docstring; ``folder`` None: plain ``jax.jit``."""

    def jit(fun: Callable, name: str) -> Callable:
        jitted = jax.jit(fun)
        if folder is None:
            return jitted
        loaded: dict = {}

        def call(*args):
            digest = _digest(key, name, args)
            if digest not in loaded:
                path = Path(folder) / f"{digest}{SUFFIX}"
                program = _load(path) if path.exists() else None
                if program is None:
                    program = jax.export.export(jitted)(*args)
                    # a read-only cache: this run traced it anyway
                    with contextlib.suppress(WriteError), io.atomic_path(path) as tmp:
                        tmp.write_bytes(program.serialize())
                loaded[digest] = jax.jit(program.call)
            return loaded[digest](*args)

        return call

    return jit
