"""Saving and loading trajectories and results; every write is atomic."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .atomic import atomic_savez, atomic_write_bytes, atomic_write_json


def ensure_writable_dir(path, field: str = "out") -> Path:
    """Create the folder `path` (and its parents) and check that a file can be
    written in it, so a long computation does not end unable to save.

    Raises:
        ValueError: naming `field` when the folder cannot be made or written.
    """
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".jaxbiped-write-check-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ValueError(
            f"{field}: cannot write to {str(path)!r} ({exc.strerror or exc})"
        ) from None
    return path


def write_or_rescue(write: Callable[[Path], dict], out, command: str) -> tuple[dict, str | None]:
    """`write(out)`; when that fails with an `OSError` (a disk that filled, a folder
    removed during the run), `write` again into a new folder under the system's
    temporary directory, so that finished work is not lost.

    Returns:
        (files, error): `write`'s result, and None, or a message naming the failure
        and the folder that holds the results instead.
    """
    out = Path(out)
    try:
        return write(out), None
    except OSError as exc:
        failure = f"writing to {str(out)!r} failed ({exc.strerror or exc})"
    rescue = Path(tempfile.mkdtemp(prefix=f"jaxbiped-{command}-"))
    return write(rescue), f"{failure}; the results are saved in {rescue} instead"


__all__ = [
    "atomic_savez",
    "atomic_write_bytes",
    "atomic_write_json",
    "cpu_model",
    "ensure_writable_dir",
    "load_gait",
    "load_trajectory",
    "machine_info",
    "package_versions",
    "write_or_rescue",
]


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
            raise ValueError(
                f"trajectory file {path}: '{name}' must have shape {shape}, got {arr.shape}"
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"trajectory file {path}: '{name}' has non-finite values")
    return Trajectory(q=q, dq=dq, u=u)


def load_gait(path):
    """A gait written by ``jaxbiped optimize --out``: (t (N+1,) s, `Trajectory`, COT or None).

    Needs t, q, dq, u in the `.npz` (`load_trajectory`'s checks, plus t starting
    at 0 and strictly increasing: the reference clock restarts at 0 at every
    impact). The optimizer's COT is the file's `cot` array if present, else
    ``solver.cot`` of the metadata JSON beside it (``gait.json`` for
    ``gait.npz``), else None.
    """
    path = Path(path)
    traj = load_trajectory(path)
    data = np.load(path)
    if "t" not in data:
        raise ValueError(f"trajectory file {path} has no array 't' (needs t, q, dq, u)")
    t = np.asarray(data["t"], dtype=float)
    n = traj.q.shape[0] - 1
    if t.shape != (n + 1,):
        raise ValueError(f"trajectory file {path}: 't' must have shape {(n + 1,)}, got {t.shape}")
    if not (np.all(np.isfinite(t)) and abs(t[0]) < 1e-12 and np.all(np.diff(t) > 0)):
        raise ValueError(f"trajectory file {path}: 't' must start at 0 and increase strictly")
    cot = None
    if "cot" in data and np.asarray(data["cot"]).shape == () and np.isfinite(data["cot"]):
        cot = float(data["cot"])
    else:
        meta = path.with_suffix(".json")
        if meta.is_file():
            try:
                cot = float(json.loads(meta.read_text())["solver"]["cot"])
            except (ValueError, KeyError, TypeError) as exc:
                raise ValueError(f"metadata {meta}: no readable solver.cot ({exc})") from None
    return t, traj, cot


def cpu_model() -> str | None:
    """The host CPU's model name (Linux ``/proc/cpuinfo``; else
    ``platform.processor()``), for benchmark records: XLA compiles for the
    host's instruction set, so round-off, and with it a solver's path, can
    differ between CPUs."""
    import platform

    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


def machine_info() -> dict:
    """The record of the machine a benchmark ran on: platform, CPU count and
    model, JAX's devices and the load average (1, 5, 15 min) now; every
    benchmark writes this under "machine"."""
    import os
    import platform

    import jax

    return {
        "platform": platform.platform(),
        "cpus": os.cpu_count(),
        "cpu": cpu_model(),
        "devices": [str(d) for d in jax.devices()],
        "load_average": list(os.getloadavg()),
    }


def package_versions(
    names=("jaxbiped", "jax", "jaxlib", "equinox", "diffrax", "optimistix", "numpy"),
) -> dict:
    """Installed versions of `names` (by default jaxbiped and the packages its
    results depend on; None for one that is not installed), for results files."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in names:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out
