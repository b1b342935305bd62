"""Hock-Schittkowski test problems (transcribed from the published problem
statements; start points and optimal objective values as published).

Reference: W. Hock, K. Schittkowski, "Test Examples for Nonlinear
Programming Codes", Lecture Notes in Economics and Mathematical Systems 187,
Springer 1981.  Each problem cites its number there.

Functions are written once against a tiny math namespace ``m`` (``m.sin``,
``m.vec`` ...) so the same definition drives the JAX solver (``JNP``) and
CasADi/IPOPT in the benchmark (``casadi_namespace()``, built lazily).
Conventions: ``eq(x) == 0``, ``ineq(x) >= 0``, bounds ``lower <= x <= upper``.
"""

from __future__ import annotations

import dataclasses
import math
import types
from collections.abc import Callable

import jax.numpy as jnp
import numpy as np

INF = math.inf
S3, S2 = math.sqrt(3.0), math.sqrt(2.0)

JNP = types.SimpleNamespace(
    sin=jnp.sin,
    cos=jnp.cos,
    exp=jnp.exp,
    log=jnp.log,
    sqrt=jnp.sqrt,
    vec=lambda items: jnp.stack([jnp.asarray(v) for v in items]),
)


def casadi_namespace():
    import casadi as ca

    return types.SimpleNamespace(
        sin=ca.sin,
        cos=ca.cos,
        exp=ca.exp,
        log=ca.log,
        sqrt=ca.sqrt,
        vec=lambda items: ca.vertcat(*items),
    )


@dataclasses.dataclass(frozen=True)
class HS:
    number: int
    # "bounds" (only bounds), "eq" (only equalities), "ineq" (inequalities,
    # bounds allowed), "mixed" (equalities with inequalities or bounds), or
    # "degenerate" (a singular Hessian at the solution)
    kind: str
    f: Callable
    x0: tuple
    f_star: float
    eq: Callable | None = None
    ineq: Callable | None = None
    lower: tuple | None = None
    upper: tuple | None = None

    @property
    def n(self):
        return len(self.x0)

    def jax_fns(self):
        """(fun, eq, ineq) as JAX callables ``g(x)``."""

        def wrap(g):
            return None if g is None else (lambda x, _g=g: _g(x, JNP))

        return wrap(self.f), wrap(self.eq), wrap(self.ineq)

    def bounds(self):
        lo = np.full(self.n, -INF) if self.lower is None else np.asarray(self.lower, float)
        up = np.full(self.n, INF) if self.upper is None else np.asarray(self.upper, float)
        return lo, up


def rosen(x, m):
    return 100.0 * (x[1] - x[0] ** 2) ** 2 + (1.0 - x[0]) ** 2


PROBLEMS = [
    # Hock & Schittkowski 1981, problem 1
    HS(1, "bounds", rosen, (-2.0, 1.0), 0.0, lower=(-INF, -1.5)),
    # Hock & Schittkowski 1981, problem 3
    HS(
        3,
        "bounds",
        lambda x, m: x[1] + 1e-5 * (x[1] - x[0]) ** 2,
        (10.0, 1.0),
        0.0,
        lower=(-INF, 0.0),
    ),
    # Hock & Schittkowski 1981, problem 4
    HS(
        4,
        "bounds",
        lambda x, m: (x[0] + 1.0) ** 3 / 3.0 + x[1],
        (1.125, 0.125),
        8.0 / 3.0,
        lower=(1.0, 0.0),
    ),
    # Hock & Schittkowski 1981, problem 5
    HS(
        5,
        "bounds",
        lambda x, m: m.sin(x[0] + x[1]) + (x[0] - x[1]) ** 2 - 1.5 * x[0] + 2.5 * x[1] + 1.0,
        (0.0, 0.0),
        -0.5 * S3 - math.pi / 3.0,
        lower=(-1.5, -3.0),
        upper=(4.0, 3.0),
    ),
    # Hock & Schittkowski 1981, problem 6
    HS(
        6,
        "eq",
        lambda x, m: (1.0 - x[0]) ** 2,
        (-1.2, 1.0),
        0.0,
        eq=lambda x, m: m.vec([10.0 * (x[1] - x[0] ** 2)]),
    ),
    # Hock & Schittkowski 1981, problem 7
    HS(
        7,
        "eq",
        lambda x, m: m.log(1.0 + x[0] ** 2) - x[1],
        (2.0, 2.0),
        -S3,
        eq=lambda x, m: m.vec([(1.0 + x[0] ** 2) ** 2 + x[1] ** 2 - 4.0]),
    ),
    # Hock & Schittkowski 1981, problem 9
    HS(
        9,
        "eq",
        lambda x, m: m.sin(math.pi * x[0] / 12.0) * m.cos(math.pi * x[1] / 16.0),
        (0.0, 0.0),
        -0.5,
        eq=lambda x, m: m.vec([4.0 * x[0] - 3.0 * x[1]]),
    ),
    # Hock & Schittkowski 1981, problem 10
    HS(
        10,
        "ineq",
        lambda x, m: x[0] - x[1],
        (-10.0, 10.0),
        -1.0,
        ineq=lambda x, m: m.vec([-3.0 * x[0] ** 2 + 2.0 * x[0] * x[1] - x[1] ** 2 + 1.0]),
    ),
    # Hock & Schittkowski 1981, problem 11
    HS(
        11,
        "ineq",
        lambda x, m: (x[0] - 5.0) ** 2 + x[1] ** 2 - 25.0,
        (4.9, 0.1),
        -8.498464223,
        ineq=lambda x, m: m.vec([-(x[0] ** 2) + x[1]]),
    ),
    # Hock & Schittkowski 1981, problem 12
    HS(
        12,
        "ineq",
        lambda x, m: 0.5 * x[0] ** 2 + x[1] ** 2 - x[0] * x[1] - 7.0 * x[0] - 7.0 * x[1],
        (0.0, 0.0),
        -30.0,
        ineq=lambda x, m: m.vec([25.0 - 4.0 * x[0] ** 2 - x[1] ** 2]),
    ),
    # Hock & Schittkowski 1981, problem 14
    HS(
        14,
        "mixed",
        lambda x, m: (x[0] - 2.0) ** 2 + (x[1] - 1.0) ** 2,
        (2.0, 2.0),
        9.0 - 2.875 * math.sqrt(7.0),
        eq=lambda x, m: m.vec([x[0] - 2.0 * x[1] + 1.0]),
        ineq=lambda x, m: m.vec([-0.25 * x[0] ** 2 - x[1] ** 2 + 1.0]),
    ),
    # Hock & Schittkowski 1981, problem 15
    HS(
        15,
        "ineq",
        rosen,
        (-2.0, 1.0),
        306.5,
        ineq=lambda x, m: m.vec([x[0] * x[1] - 1.0, x[0] + x[1] ** 2]),
        upper=(0.5, INF),
    ),
    # Hock & Schittkowski 1981, problem 17
    HS(
        17,
        "ineq",
        rosen,
        (-2.0, 1.0),
        1.0,
        ineq=lambda x, m: m.vec([x[1] ** 2 - x[0], x[0] ** 2 - x[1]]),
        lower=(-2.0, -INF),
        upper=(0.5, 1.0),
    ),
    # Hock & Schittkowski 1981, problem 18
    HS(
        18,
        "ineq",
        lambda x, m: 0.01 * x[0] ** 2 + x[1] ** 2,
        (2.0, 2.0),
        5.0,
        ineq=lambda x, m: m.vec([x[0] * x[1] - 25.0, x[0] ** 2 + x[1] ** 2 - 25.0]),
        lower=(2.0, 0.0),
        upper=(50.0, 50.0),
    ),
    # Hock & Schittkowski 1981, problem 19
    HS(
        19,
        "ineq",
        lambda x, m: (x[0] - 10.0) ** 3 + (x[1] - 20.0) ** 3,
        (20.1, 5.84),
        -6961.81381,
        ineq=lambda x, m: m.vec(
            [
                (x[0] - 5.0) ** 2 + (x[1] - 5.0) ** 2 - 100.0,
                -((x[1] - 5.0) ** 2) - (x[0] - 6.0) ** 2 + 82.81,
            ]
        ),
        lower=(13.0, 0.0),
        upper=(100.0, 100.0),
    ),
    # Hock & Schittkowski 1981, problem 21
    HS(
        21,
        "ineq",
        lambda x, m: 0.01 * x[0] ** 2 + x[1] ** 2 - 100.0,
        (-1.0, -1.0),
        -99.96,
        ineq=lambda x, m: m.vec([10.0 * x[0] - x[1] - 10.0]),
        lower=(2.0, -50.0),
        upper=(50.0, 50.0),
    ),
    # Hock & Schittkowski 1981, problem 22
    HS(
        22,
        "ineq",
        lambda x, m: (x[0] - 2.0) ** 2 + (x[1] - 1.0) ** 2,
        (2.0, 2.0),
        1.0,
        ineq=lambda x, m: m.vec([-x[0] - x[1] + 2.0, -(x[0] ** 2) + x[1]]),
    ),
    # Hock & Schittkowski 1981, problem 23
    HS(
        23,
        "ineq",
        lambda x, m: x[0] ** 2 + x[1] ** 2,
        (3.0, 1.0),
        2.0,
        ineq=lambda x, m: m.vec(
            [
                x[0] + x[1] - 1.0,
                x[0] ** 2 + x[1] ** 2 - 1.0,
                9.0 * x[0] ** 2 + x[1] ** 2 - 9.0,
                x[0] ** 2 - x[1],
                x[1] ** 2 - x[0],
            ]
        ),
        lower=(-50.0, -50.0),
        upper=(50.0, 50.0),
    ),
    # Hock & Schittkowski 1981, problem 24
    HS(
        24,
        "ineq",
        lambda x, m: ((x[0] - 3.0) ** 2 - 9.0) * x[1] ** 3 / (27.0 * S3),
        (1.0, 0.5),
        -1.0,
        ineq=lambda x, m: m.vec([x[0] / S3 - x[1], x[0] + S3 * x[1], -x[0] - S3 * x[1] + 6.0]),
        lower=(0.0, 0.0),
    ),
    # Hock & Schittkowski 1981, problem 26 (singular Hessian at the solution)
    HS(
        26,
        "degenerate",
        lambda x, m: (x[0] - x[1]) ** 2 + (x[1] - x[2]) ** 4,
        (-2.6, 2.0, 2.0),
        0.0,
        eq=lambda x, m: m.vec([(1.0 + x[1] ** 2) * x[0] + x[2] ** 4 - 3.0]),
    ),
    # Hock & Schittkowski 1981, problem 27
    HS(
        27,
        "eq",
        lambda x, m: 0.01 * (x[0] - 1.0) ** 2 + (x[1] - x[0] ** 2) ** 2,
        (2.0, 2.0, 2.0),
        0.04,
        eq=lambda x, m: m.vec([x[0] + x[2] ** 2 + 1.0]),
    ),
    # Hock & Schittkowski 1981, problem 28
    HS(
        28,
        "eq",
        lambda x, m: (x[0] + x[1]) ** 2 + (x[1] + x[2]) ** 2,
        (-4.0, 1.0, 1.0),
        0.0,
        eq=lambda x, m: m.vec([x[0] + 2.0 * x[1] + 3.0 * x[2] - 1.0]),
    ),
    # Hock & Schittkowski 1981, problem 29
    HS(
        29,
        "ineq",
        lambda x, m: -x[0] * x[1] * x[2],
        (1.0, 1.0, 1.0),
        -16.0 * S2,
        ineq=lambda x, m: m.vec([-(x[0] ** 2) - 2.0 * x[1] ** 2 - 4.0 * x[2] ** 2 + 48.0]),
    ),
    # Hock & Schittkowski 1981, problem 30
    HS(
        30,
        "ineq",
        lambda x, m: x[0] ** 2 + x[1] ** 2 + x[2] ** 2,
        (1.0, 1.0, 1.0),
        1.0,
        ineq=lambda x, m: m.vec([x[0] ** 2 + x[1] ** 2 - 1.0]),
        lower=(1.0, -10.0, -10.0),
        upper=(10.0, 10.0, 10.0),
    ),
    # Hock & Schittkowski 1981, problem 31
    HS(
        31,
        "ineq",
        lambda x, m: 9.0 * x[0] ** 2 + x[1] ** 2 + 9.0 * x[2] ** 2,
        (1.0, 1.0, 1.0),
        6.0,
        ineq=lambda x, m: m.vec([x[0] * x[1] - 1.0]),
        lower=(-10.0, 1.0, -10.0),
        upper=(10.0, 10.0, 1.0),
    ),
    # Hock & Schittkowski 1981, problem 32
    HS(
        32,
        "mixed",
        lambda x, m: (x[0] + 3.0 * x[1] + x[2]) ** 2 + 4.0 * (x[0] - x[1]) ** 2,
        (0.1, 0.7, 0.2),
        1.0,
        eq=lambda x, m: m.vec([1.0 - x[0] - x[1] - x[2]]),
        ineq=lambda x, m: m.vec([6.0 * x[1] + 4.0 * x[2] - x[0] ** 3 - 3.0]),
        lower=(0.0, 0.0, 0.0),
    ),
    # Hock & Schittkowski 1981, problem 33
    HS(
        33,
        "ineq",
        lambda x, m: (x[0] - 1.0) * (x[0] - 2.0) * (x[0] - 3.0) + x[2],
        (0.0, 0.0, 3.0),
        S2 - 6.0,
        ineq=lambda x, m: m.vec(
            [x[2] ** 2 - x[0] ** 2 - x[1] ** 2, x[0] ** 2 + x[1] ** 2 + x[2] ** 2 - 4.0]
        ),
        lower=(0.0, 0.0, 0.0),
        upper=(INF, INF, 5.0),
    ),
    # Hock & Schittkowski 1981, problem 34
    HS(
        34,
        "ineq",
        lambda x, m: -x[0],
        (0.0, 1.05, 2.9),
        -math.log(math.log(10.0)),
        ineq=lambda x, m: m.vec([x[1] - m.exp(x[0]), x[2] - m.exp(x[1])]),
        lower=(0.0, 0.0, 0.0),
        upper=(100.0, 100.0, 10.0),
    ),
    # Hock & Schittkowski 1981, problem 35
    HS(
        35,
        "ineq",
        lambda x, m: (
            9.0
            - 8.0 * x[0]
            - 6.0 * x[1]
            - 4.0 * x[2]
            + 2.0 * x[0] ** 2
            + 2.0 * x[1] ** 2
            + x[2] ** 2
            + 2.0 * x[0] * x[1]
            + 2.0 * x[0] * x[2]
        ),
        (0.5, 0.5, 0.5),
        1.0 / 9.0,
        ineq=lambda x, m: m.vec([3.0 - x[0] - x[1] - 2.0 * x[2]]),
        lower=(0.0, 0.0, 0.0),
    ),
    # Hock & Schittkowski 1981, problem 36
    HS(
        36,
        "ineq",
        lambda x, m: -x[0] * x[1] * x[2],
        (10.0, 10.0, 10.0),
        -3300.0,
        ineq=lambda x, m: m.vec([72.0 - x[0] - 2.0 * x[1] - 2.0 * x[2]]),
        lower=(0.0, 0.0, 0.0),
        upper=(20.0, 11.0, 42.0),
    ),
    # Hock & Schittkowski 1981, problem 37
    HS(
        37,
        "ineq",
        lambda x, m: -x[0] * x[1] * x[2],
        (10.0, 10.0, 10.0),
        -3456.0,
        ineq=lambda x, m: m.vec(
            [72.0 - x[0] - 2.0 * x[1] - 2.0 * x[2], x[0] + 2.0 * x[1] + 2.0 * x[2]]
        ),
        lower=(0.0, 0.0, 0.0),
        upper=(42.0, 42.0, 42.0),
    ),
    # Hock & Schittkowski 1981, problem 38
    HS(
        38,
        "bounds",
        lambda x, m: (
            100.0 * (x[1] - x[0] ** 2) ** 2
            + (1.0 - x[0]) ** 2
            + 90.0 * (x[3] - x[2] ** 2) ** 2
            + (1.0 - x[2]) ** 2
            + 10.1 * ((x[1] - 1.0) ** 2 + (x[3] - 1.0) ** 2)
            + 19.8 * (x[1] - 1.0) * (x[3] - 1.0)
        ),
        (-3.0, -1.0, -3.0, -1.0),
        0.0,
        lower=(-10.0,) * 4,
        upper=(10.0,) * 4,
    ),
    # Hock & Schittkowski 1981, problem 39
    HS(
        39,
        "eq",
        lambda x, m: -x[0],
        (2.0, 2.0, 2.0, 2.0),
        -1.0,
        eq=lambda x, m: m.vec([x[1] - x[0] ** 3 - x[2] ** 2, x[0] ** 2 - x[1] - x[3] ** 2]),
    ),
    # Hock & Schittkowski 1981, problem 40
    HS(
        40,
        "eq",
        lambda x, m: -x[0] * x[1] * x[2] * x[3],
        (0.8, 0.8, 0.8, 0.8),
        -0.25,
        eq=lambda x, m: m.vec(
            [x[0] ** 3 + x[1] ** 2 - 1.0, x[0] ** 2 * x[3] - x[2], x[3] ** 2 - x[1]]
        ),
    ),
    # Hock & Schittkowski 1981, problem 41
    HS(
        41,
        "mixed",
        lambda x, m: 2.0 - x[0] * x[1] * x[2],
        (2.0, 2.0, 2.0, 2.0),
        52.0 / 27.0,
        eq=lambda x, m: m.vec([x[0] + 2.0 * x[1] + 2.0 * x[2] - x[3]]),
        lower=(0.0,) * 4,
        upper=(1.0, 1.0, 1.0, 2.0),
    ),
    # Hock & Schittkowski 1981, problem 42
    HS(
        42,
        "eq",
        lambda x, m: (x[0] - 1.0) ** 2 + (x[1] - 2.0) ** 2 + (x[2] - 3.0) ** 2 + (x[3] - 4.0) ** 2,
        (1.0, 1.0, 1.0, 1.0),
        28.0 - 10.0 * S2,
        eq=lambda x, m: m.vec([x[0] - 2.0, x[2] ** 2 + x[3] ** 2 - 2.0]),
    ),
    # Hock & Schittkowski 1981, problem 43 (Rosen-Suzuki)
    HS(
        43,
        "ineq",
        lambda x, m: (
            x[0] ** 2
            + x[1] ** 2
            + 2.0 * x[2] ** 2
            + x[3] ** 2
            - 5.0 * x[0]
            - 5.0 * x[1]
            - 21.0 * x[2]
            + 7.0 * x[3]
        ),
        (0.0, 0.0, 0.0, 0.0),
        -44.0,
        ineq=lambda x, m: m.vec(
            [
                8.0 - x[0] ** 2 - x[1] ** 2 - x[2] ** 2 - x[3] ** 2 - x[0] + x[1] - x[2] + x[3],
                10.0 - x[0] ** 2 - 2.0 * x[1] ** 2 - x[2] ** 2 - 2.0 * x[3] ** 2 + x[0] + x[3],
                5.0 - 2.0 * x[0] ** 2 - x[1] ** 2 - x[2] ** 2 - 2.0 * x[0] + x[1] + x[3],
            ]
        ),
    ),
    # Hock & Schittkowski 1981, problem 45
    HS(
        45,
        "bounds",
        lambda x, m: 2.0 - x[0] * x[1] * x[2] * x[3] * x[4] / 120.0,
        (2.0,) * 5,
        1.0,
        lower=(0.0,) * 5,
        upper=(1.0, 2.0, 3.0, 4.0, 5.0),
    ),
    # Hock & Schittkowski 1981, problem 46 (singular Hessian at the solution)
    HS(
        46,
        "degenerate",
        lambda x, m: (x[0] - x[1]) ** 2 + (x[2] - 1.0) ** 2 + (x[3] - 1.0) ** 4 + (x[4] - 1.0) ** 6,
        (0.5 * S2, 1.75, 0.5, 2.0, 2.0),
        0.0,
        eq=lambda x, m: m.vec(
            [x[0] ** 2 * x[3] + m.sin(x[3] - x[4]) - 1.0, x[1] + x[2] ** 4 * x[3] ** 2 - 2.0]
        ),
    ),
    # Hock & Schittkowski 1981, problem 48
    HS(
        48,
        "eq",
        lambda x, m: (x[0] - 1.0) ** 2 + (x[1] - x[2]) ** 2 + (x[3] - x[4]) ** 2,
        (3.0, 5.0, -3.0, 2.0, -2.0),
        0.0,
        eq=lambda x, m: m.vec(
            [x[0] + x[1] + x[2] + x[3] + x[4] - 5.0, x[2] - 2.0 * (x[3] + x[4]) + 3.0]
        ),
    ),
    # Hock & Schittkowski 1981, problem 50
    HS(
        50,
        "eq",
        lambda x, m: (
            (x[0] - x[1]) ** 2 + (x[1] - x[2]) ** 2 + (x[2] - x[3]) ** 4 + (x[3] - x[4]) ** 2
        ),
        (35.0, -31.0, 11.0, 5.0, -5.0),
        0.0,
        eq=lambda x, m: m.vec(
            [
                x[0] + 2.0 * x[1] + 3.0 * x[2] - 6.0,
                x[1] + 2.0 * x[2] + 3.0 * x[3] - 6.0,
                x[2] + 2.0 * x[3] + 3.0 * x[4] - 6.0,
            ]
        ),
    ),
    # Hock & Schittkowski 1981, problem 51
    HS(
        51,
        "eq",
        lambda x, m: (
            (x[0] - x[1]) ** 2 + (x[1] + x[2] - 2.0) ** 2 + (x[3] - 1.0) ** 2 + (x[4] - 1.0) ** 2
        ),
        (2.5, 0.5, 2.0, -1.0, 0.5),
        0.0,
        eq=lambda x, m: m.vec([x[0] + 3.0 * x[1] - 4.0, x[2] + x[3] - 2.0 * x[4], x[1] - x[4]]),
    ),
    # Hock & Schittkowski 1981, problem 52
    HS(
        52,
        "eq",
        lambda x, m: (
            (4.0 * x[0] - x[1]) ** 2
            + (x[1] + x[2] - 2.0) ** 2
            + (x[3] - 1.0) ** 2
            + (x[4] - 1.0) ** 2
        ),
        (2.0,) * 5,
        1859.0 / 349.0,
        eq=lambda x, m: m.vec([x[0] + 3.0 * x[1], x[2] + x[3] - 2.0 * x[4], x[1] - x[4]]),
    ),
    # Hock & Schittkowski 1981, problem 53
    HS(
        53,
        "mixed",
        lambda x, m: (
            (x[0] - x[1]) ** 2 + (x[1] + x[2] - 2.0) ** 2 + (x[3] - 1.0) ** 2 + (x[4] - 1.0) ** 2
        ),
        (2.0,) * 5,
        176.0 / 43.0,
        eq=lambda x, m: m.vec([x[0] + 3.0 * x[1], x[2] + x[3] - 2.0 * x[4], x[1] - x[4]]),
        lower=(-10.0,) * 5,
        upper=(10.0,) * 5,
    ),
    # Hock & Schittkowski 1981, problem 71
    HS(
        71,
        "mixed",
        lambda x, m: x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2],
        (1.0, 5.0, 5.0, 1.0),
        17.0140173,
        eq=lambda x, m: m.vec([x[0] ** 2 + x[1] ** 2 + x[2] ** 2 + x[3] ** 2 - 40.0]),
        ineq=lambda x, m: m.vec([x[0] * x[1] * x[2] * x[3] - 25.0]),
        lower=(1.0,) * 4,
        upper=(5.0,) * 4,
    ),
    # Hock & Schittkowski 1981, problem 76
    HS(
        76,
        "ineq",
        lambda x, m: (
            x[0] ** 2
            + 0.5 * x[1] ** 2
            + x[2] ** 2
            + 0.5 * x[3] ** 2
            - x[0] * x[2]
            + x[2] * x[3]
            - x[0]
            - 3.0 * x[1]
            + x[2]
            - x[3]
        ),
        (0.5,) * 4,
        -4.681818181,
        ineq=lambda x, m: m.vec(
            [
                5.0 - x[0] - 2.0 * x[1] - x[2] - x[3],
                4.0 - 3.0 * x[0] - x[1] - 2.0 * x[2] + x[3],
                x[1] + 4.0 * x[2] - 1.5,
            ]
        ),
        lower=(0.0,) * 4,
    ),
    # Hock & Schittkowski 1981, problem 78
    HS(
        78,
        "eq",
        lambda x, m: x[0] * x[1] * x[2] * x[3] * x[4],
        (-2.0, 1.5, 2.0, -1.0, -1.0),
        -2.91970041,
        eq=lambda x, m: m.vec(
            [
                x[0] ** 2 + x[1] ** 2 + x[2] ** 2 + x[3] ** 2 + x[4] ** 2 - 10.0,
                x[1] * x[2] - 5.0 * x[3] * x[4],
                x[0] ** 3 + x[1] ** 3 + 1.0,
            ]
        ),
    ),
    # Hock & Schittkowski 1981, problem 79
    HS(
        79,
        "eq",
        lambda x, m: (
            (x[0] - 1.0) ** 2
            + (x[0] - x[1]) ** 2
            + (x[1] - x[2]) ** 2
            + (x[2] - x[3]) ** 4
            + (x[3] - x[4]) ** 4
        ),
        (2.0,) * 5,
        0.0787768209,
        eq=lambda x, m: m.vec(
            [
                x[0] + x[1] ** 2 + x[2] ** 3 - 2.0 - 3.0 * S2,
                x[1] - x[2] ** 2 + x[3] + 2.0 - 2.0 * S2,
                x[0] * x[4] - 2.0,
            ]
        ),
    ),
    # Hock & Schittkowski 1981, problem 80
    HS(
        80,
        "mixed",
        lambda x, m: m.exp(x[0] * x[1] * x[2] * x[3] * x[4]),
        (-2.0, 2.0, 2.0, -1.0, -1.0),
        0.0539498478,
        eq=lambda x, m: m.vec(
            [
                x[0] ** 2 + x[1] ** 2 + x[2] ** 2 + x[3] ** 2 + x[4] ** 2 - 10.0,
                x[1] * x[2] - 5.0 * x[3] * x[4],
                x[0] ** 3 + x[1] ** 3 + 1.0,
            ]
        ),
        lower=(-2.3, -2.3, -3.2, -3.2, -3.2),
        upper=(2.3, 2.3, 3.2, 3.2, 3.2),
    ),
]

# Problems where a local method from the published start may end at another
# local minimum or stall (IPOPT included): benchmark only, not test targets.
# In the recorded benchmark (`python -m benchmarks nlp_vs_ipopt`) both solvers
# reach the published points of HS16 and HS20 and neither HS13's;
# tests/test_nlp_features.py checks HS16.
HARD = [
    # Hock & Schittkowski 1981, problem 13 (LICQ fails at the solution)
    HS(
        13,
        "degenerate",
        lambda x, m: (x[0] - 2.0) ** 2 + x[1] ** 2,
        (-2.0, -2.0),
        1.0,
        ineq=lambda x, m: m.vec([(1.0 - x[0]) ** 3 - x[1]]),
        lower=(0.0, 0.0),
    ),
    # Hock & Schittkowski 1981, problem 16
    HS(
        16,
        "ineq",
        rosen,
        (-2.0, 1.0),
        0.25,
        ineq=lambda x, m: m.vec([x[0] + x[1] ** 2, x[0] ** 2 + x[1]]),
        lower=(-0.5, -INF),
        upper=(0.5, 1.0),
    ),
    # Hock & Schittkowski 1981, problem 20
    HS(
        20,
        "ineq",
        rosen,
        (-2.0, 1.0),
        40.19872981,
        ineq=lambda x, m: m.vec([x[0] + x[1] ** 2, x[0] ** 2 + x[1], x[0] ** 2 + x[1] ** 2 - 1.0]),
        lower=(-0.5, -INF),
        upper=(0.5, INF),
    ),
]

BY_NUMBER = {p.number: p for p in PROBLEMS + HARD}
