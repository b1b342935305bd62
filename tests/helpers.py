"""Shared test utilities."""

import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np


def random_states(rng, n):
    """Random walking-like configurations and velocities: (n, 5), (n, 5)."""
    q = np.array([np.pi, np.pi, 0.0, 0.0, 0.0]) + rng.uniform(-0.8, 0.8, size=(n, 5))
    dq = rng.uniform(-3.0, 3.0, size=(n, 5))
    return q, dq


def central_difference(f, x, eps=1e-6):
    """Central finite-difference Jacobian of f: R^n -> R^m at x (m, n)."""
    x = np.asarray(x, dtype=float)
    cols = []
    for i in range(x.size):
        e = np.zeros_like(x)
        e.flat[i] = eps
        cols.append((np.asarray(f(x + e)) - np.asarray(f(x - e))) / (2 * eps))
    return np.stack(cols, axis=-1)


def run_until_killed(cmd, env, watch, pattern="*", kill_after=None, timeout=1200):
    """Run `cmd` in a subprocess; with `kill_after` (s), SIGKILL it that long
    after a file matching `pattern` first appears in `watch` that was not there
    before. Returns whether it was killed (False: it finished first, with
    exit code 0)."""
    watch = Path(watch)

    def files():
        return set(watch.glob(pattern)) if watch.exists() else set()

    before = files()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        if kill_after is None:
            assert proc.wait(timeout=timeout) == 0
            return False
        t0 = time.time()
        while not files() - before:
            if proc.poll() is not None:
                assert proc.returncode == 0
                return False
            assert time.time() - t0 < timeout, f"no new {pattern} in {watch}"
            time.sleep(0.02)
        time.sleep(kill_after)
        if proc.poll() is not None:
            assert proc.returncode == 0
            return False
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        return True
    finally:
        proc.kill()
        proc.wait()


def median_gap(paths) -> float:
    """Median time (s) between the modification times of `paths`, in order."""
    stamps = sorted(Path(p).stat().st_mtime_ns for p in paths)
    return float(np.median(np.diff(stamps))) * 1e-9
