"""Shared test utilities."""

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
