"""Results on disk: every file is written to a temporary name in its folder, then renamed.

A reader therefore sees either the previous complete file or the new complete one, never a
partial write, even if the writer is killed.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from contextlib import contextmanager, suppress
from pathlib import Path
from typing import Any

import numpy as np

from jaxquad.app.failures import WriteError

__all__ = [
    "NOT_AVAILABLE",
    "atomic_path",
    "available",
    "number",
    "remove_orphans",
    "temporary",
    "to_jsonable",
    "write_csv",
    "write_json",
    "write_npz",
    "write_toml",
]


_TEMPORARY = ".tmp"  # the suffix of the temporary file of an atomic write: ``.NAME.XXXXXXXX.tmp``


@contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; on success rename it to ``path`` (atomic on POSIX).
    An OSError of making the folder, the temporary file or the rename, or of writing the yielded
    path, is raised as a WriteError (``jaxquad.app.failures``) naming ``path``; the temporary file
    goes (where the file system still allows: else the next run into the folder deletes it,
    ``remove_orphans``)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=_TEMPORARY, dir=path.parent)
    except OSError as err:
        raise WriteError(err.errno, err.strerror, str(path)) from err
    try:
        os.close(fd)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual permissions
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException as err:
        with suppress(OSError):
            Path(tmp).unlink(missing_ok=True)
        if isinstance(err, OSError) and not isinstance(err, WriteError):
            raise WriteError(err.errno, err.strerror, str(path)) from err
        raise


def temporary(path) -> bool:
    """Whether ``path`` is named as a temporary file of an atomic write (``.NAME.XXXXXXXX.tmp``) or of a
    probe of a folder's writability: what no run keeps, and another process may hold for a moment."""
    name = Path(path).name
    return name.startswith(".") and name.endswith(_TEMPORARY)


def remove_orphans(folder) -> list:
    """Delete the temporary files that atomic writes of a killed process left in ``folder`` and its
    subfolders; returns their paths."""
    orphans = [p for p in Path(folder).rglob(f".*{_TEMPORARY}") if p.is_file()]
    for path in orphans:
        path.unlink(missing_ok=True)
    return orphans


def to_jsonable(value):
    """Arrays and NumPy scalars to lists and floats; NaN and inf to None (JSON has neither)."""
    if isinstance(value, dict):
        return {k: to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if hasattr(value, "shape") or isinstance(value, (np.generic, float, int, bool)):
        arr = np.asarray(value)
        if arr.dtype == bool:
            return arr.tolist()
        if arr.ndim == 0:
            item = arr.item()
            return None if isinstance(item, float) and not math.isfinite(item) else item
        return [to_jsonable(v) for v in arr]
    return value


NOT_AVAILABLE = "n/a"  # what a result shows for a metric that a run cannot give (NaN, inf)


def available(value):
    """A JSON value (``to_jsonable``) with every None, the place of a NaN or inf, as ``NOT_AVAILABLE``."""
    if isinstance(value, dict):
        return {k: available(v) for k, v in value.items()}
    if isinstance(value, list):
        return [available(v) for v in value]
    return NOT_AVAILABLE if value is None else value


def number(value, spec: str) -> str:
    """``value`` formatted with ``spec``, or ``NOT_AVAILABLE`` for None, NaN, inf and ``NOT_AVAILABLE``."""
    if value is None or value == NOT_AVAILABLE or not math.isfinite(value):
        return NOT_AVAILABLE
    return format(value, spec)


def write_json(path, data) -> None:
    """Write ``data`` as indented JSON, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(to_jsonable(data), indent=2) + "\n")


def write_npz(path, arrays: dict) -> None:
    """Write a dict of arrays as an uncompressed .npz, atomically."""
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        named: dict[str, Any] = {k: np.asarray(v) for k, v in arrays.items()}
        np.savez(handle, **named)


def write_csv(path, columns: dict) -> None:
    """Write equal-length columns as CSV with a header, atomically; an (N, k) column becomes the
    columns ``name[0]`` … ``name[k-1]``; numbers in full precision, booleans as 0/1."""
    names, blocks = [], []
    for name, value in columns.items():
        arr = np.asarray(value)
        if arr.ndim == 1:
            names.append(name)
        else:
            names += [f"{name}[{i}]" for i in range(int(np.prod(arr.shape[1:])))]
        blocks.append(arr.reshape(len(arr), -1).astype(np.float64))
    with atomic_path(path) as tmp:
        np.savetxt(tmp, np.hstack(blocks), fmt="%.17g", delimiter=",", header=",".join(names), comments="")


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)  # a JSON string is a TOML basic string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    value = float(value) if not isinstance(value, int) else value
    return repr(value) if math.isfinite(value) else ("inf" if value > 0 else "-inf" if value < 0 else "nan")


def write_toml(path, tables: dict, header: str = "") -> None:
    """Write ``{"section.sub": {key: value}}`` (numbers, strings, booleans and lists of them) as TOML,
    atomically; ``header`` lines become ``#`` comments at the top; a first section ``""`` holds the
    top-level keys."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    for section, keys in tables.items():
        lines += (["", f"[{section}]"] if section else [""]) + [
            f"{name} = {_toml_value(np.asarray(v).tolist() if hasattr(v, 'shape') else v)}" for name, v in keys.items()
        ]
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines).lstrip("\n") + "\n")
