"""Saving and loading trajectories and results; every write is atomic."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import numpy as np


def atomic_write_bytes(path, data: bytes) -> Path:
    """Write `data` to `path` via a temporary file and `os.replace` (atomic on POSIX)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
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


def atomic_write_json(path, obj) -> Path:
    return atomic_write_bytes(path, (json.dumps(obj, indent=2, default=_jsonable) + "\n").encode())


def _jsonable(x):
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def atomic_savez(path, **arrays) -> Path:
    import io

    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def load_trajectory(path, knots: int | None = None, n_inputs: int | None = None):
    """Read an `.npz` with arrays t (N+1,), q (N+1, 5), dq (N+1, 5), u (N, 4).

    Raises `ValueError` naming the file and the array when something is missing
    or has the wrong shape (`knots` and `n_inputs` check N and the rows of u).
    """
    from .gait.spec import Trajectory

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"trajectory file not found: {path}")
    try:
        data = np.load(path)
    except Exception as exc:  # numpy raises several types for a bad file
        raise ValueError(f"cannot read trajectory file {path}: {exc}") from None
    for name in ("q", "dq", "u"):
        if name not in data:
            raise ValueError(f"trajectory file {path} has no array '{name}' (needs t, q, dq, u)")
    q, dq, u = (np.asarray(data[k], dtype=float) for k in ("q", "dq", "u"))
    n = q.shape[0] - 1 if knots is None else knots
    nu = n if n_inputs is None else n_inputs
    for name, arr, shape in (("q", q, (n + 1, 5)), ("dq", dq, (n + 1, 5)), ("u", u, (nu, 4))):
        if arr.shape != shape:
            raise ValueError(f"trajectory file {path}: '{name}' must have shape {shape}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"trajectory file {path}: '{name}' has non-finite values")
    return Trajectory(q=q, dq=dq, u=u)


def package_versions() -> dict:
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in ("jaxbiped", "jax", "jaxlib", "equinox", "diffrax", "optax", "numpy"):
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out
