"""The `metadata` block of a results file, and the atomic write of the file."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
import tempfile
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("jaxbiped", "jax", "jaxlib", "casadi", "numpy", "scipy", "diffrax", "equinox")


def cpu_model() -> str | None:
    """The first ``model name`` of /proc/cpuinfo (None where there is none)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


def git_commit() -> str | None:
    """The checkout's commit, with ``-dirty`` when tracked files differ from it."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
    return head + ("-dirty" if dirty else "")


def versions() -> dict:
    out = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = None
    return out


def collect(quick: bool, settings: dict) -> dict:
    """Machine, versions, command line, mode, settings and commit of this run."""
    import jax

    return {
        "machine": {
            "cpu": cpu_model(),
            "cores": os.cpu_count(),
            "os": platform.platform(),
            "jax_devices": [str(d) for d in jax.devices()],
            "load_average": list(os.getloadavg()),
        },
        "versions": versions(),
        "command": " ".join(["python", "-m", "benchmarks", *sys.argv[1:]]),
        "mode": "quick" if quick else "full",
        "settings": settings,
        "git_commit": git_commit(),
    }


def _jsonable(x):
    import numpy as np

    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    if isinstance(x, np.ndarray):
        return x.tolist()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def write_results(path: Path, metadata: dict, results: dict) -> Path:
    """Write ``{"metadata", "results"}`` to `path` through a temporary file and `os.replace`."""
    data = (
        json.dumps({"metadata": metadata, "results": results}, indent=1, default=_jsonable) + "\n"
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(data)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path
