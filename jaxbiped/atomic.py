"""Atomic file writes: a temporary file in the target's folder, then `os.replace`.

A leaf module (numpy and the standard library only), so that anything, the
compilation and sparsity caches included, can write files without importing
the rest of the package.
"""

from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np

__all__ = ["atomic_savez", "atomic_write_bytes", "atomic_write_json", "json_text"]

# mkstemp creates its file 0600; a written file should get the mode a plain
# open() would give it. The umask is read once, here: reading it means setting
# it, which another thread's file creation could see.
_UMASK = os.umask(0)
os.umask(_UMASK)


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write `data` to `path` via a temporary file and `os.replace` (atomic on POSIX)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def json_text(obj, indent: int | None = 2) -> str:
    """`obj` as JSON text, numpy scalars and arrays as numbers and lists."""
    return json.dumps(obj, indent=indent, default=_jsonable)


def atomic_write_json(path, obj, indent: int = 2) -> Path:
    """Write `obj` as indented JSON (numpy scalars and arrays as numbers and lists)."""
    return atomic_write_bytes(path, (json_text(obj, indent) + "\n").encode())


def _jsonable(x):
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def atomic_savez(path, **arrays) -> Path:
    """`np.savez` of `arrays` to `path`, atomically."""
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())
