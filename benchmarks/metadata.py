"""The `metadata` block of a results file, and the atomic write of the file."""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from pathlib import Path

from jaxbiped import reproducible
from jaxbiped.atomic import atomic_write_json
from jaxbiped.io import cpu_model, package_versions

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("jaxbiped", "jax", "jaxlib", "casadi", "numpy", "scipy", "diffrax", "equinox")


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
    return {"python": platform.python_version(), **package_versions(PACKAGES)}


def collect(quick: bool, settings: dict) -> dict:
    """Machine, versions, command line, mode, numerics, settings and commit of this run."""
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
        # default or reproducible numerics (jaxbiped.reproducible): which
        # round-off produced the numbers
        "numerics": reproducible.mode(),
        "settings": settings,
        "git_commit": git_commit(),
    }


def write_results(path: Path, metadata: dict, results: dict) -> Path:
    """Write ``{"metadata", "results"}`` to `path` atomically."""
    return atomic_write_json(path, {"metadata": metadata, "results": results}, indent=1)
