"""Results on disk: every file is written to a temporary name in its folder, then renamed.

A reader therefore sees either the previous complete file or the new complete one, never a
partial write, even if the writer is killed.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

__all__ = ["atomic_path", "write_json", "write_npz", "to_jsonable"]


@contextmanager
def atomic_path(path):
    """Yield a temporary path beside ``path``; on success rename it to ``path`` (atomic on POSIX)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual permissions
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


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


def write_json(path, data) -> None:
    """Write ``data`` as indented JSON, atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(to_jsonable(data), indent=2) + "\n")


def write_npz(path, arrays: dict) -> None:
    """Write a dict of arrays as an uncompressed .npz, atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as handle:
            np.savez(handle, **{k: np.asarray(v) for k, v in arrays.items()})
