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

import jax
import jax.numpy as jnp
import jax.scipy.special
import numpy as np

INF = math.inf
S3, S2 = math.sqrt(3.0), math.sqrt(2.0)

JNP = types.SimpleNamespace(
    sin=jnp.sin,
    cos=jnp.cos,
    exp=jnp.exp,
    log=jnp.log,
    sqrt=jnp.sqrt,
    erf=jax.scipy.special.erf,
    vec=lambda items: jnp.stack([jnp.asarray(v) for v in items]),
    const=jnp.asarray,
    sum=jnp.sum,
)


def casadi_namespace():
    import casadi as ca

    return types.SimpleNamespace(
        sin=ca.sin,
        cos=ca.cos,
        exp=ca.exp,
        log=ca.log,
        sqrt=ca.sqrt,
        erf=ca.erf,
        vec=lambda items: ca.vertcat(*items),
        const=ca.DM,
        sum=ca.sum1,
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
    # objective values of other known local minima (published, or where IPOPT
    # or jaxbiped.nlp converges from the published start): reaching one is not
    # a failure
    f_local: tuple = ()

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


def _pw(a, p, m):
    """``a ** p`` for a positive base and a real exponent."""
    return m.exp(p * m.log(a))


def _phi(t, m):
    """Standard normal distribution function."""
    return 0.5 * (1.0 + m.erf(t / S2))


_HS25_I = np.arange(1.0, 100.0)
_HS25_U = 25.0 + (-50.0 * np.log(0.01 * _HS25_I)) ** (2.0 / 3.0)


def _hs25(x, m):
    # as one vector expression: 99 unrolled terms take minutes to compile
    u, i = m.const(_HS25_U), m.const(_HS25_I)
    return m.sum((-0.01 * i + m.exp(-m.exp(x[2] * m.log(u - x[1])) / x[0])) ** 2)


_HS57_A = [8.0] * 2 + [10.0] * 4 + [12.0] * 4 + [14.0] * 3 + [16.0] * 3 + [18.0] * 2
_HS57_A += [20.0] * 3 + [22.0] * 3 + [24.0] * 3 + [26.0] * 3 + [28.0] * 2 + [30.0] * 3
_HS57_A += [32.0] * 2 + [34.0] + [36.0] * 2 + [38.0] * 2 + [40.0, 42.0]
_HS57_B = [0.49, 0.49, 0.48, 0.47, 0.48, 0.47, 0.46, 0.46, 0.45, 0.43, 0.45, 0.43, 0.43]
_HS57_B += [0.44, 0.43, 0.43, 0.46, 0.45, 0.42, 0.42, 0.43, 0.41, 0.41, 0.40, 0.42, 0.40]
_HS57_B += [0.40, 0.41, 0.40, 0.41, 0.41, 0.40, 0.40, 0.40, 0.38, 0.41, 0.40, 0.40, 0.41]
_HS57_B += [0.38, 0.40, 0.40, 0.39, 0.39]


def _hs57(x, m):
    a, b = m.const(np.asarray(_HS57_A)), m.const(np.asarray(_HS57_B))
    return m.sum((b - x[0] - (0.49 - x[0]) * m.exp(-x[1] * (a - 8.0))) ** 2)


def _hs62(x, m):
    x1, x2, x3 = x[0], x[1], x[2]
    return -32.174 * (
        255.0 * m.log((x1 + x2 + x3 + 0.03) / (0.09 * x1 + x2 + x3 + 0.03))
        + 280.0 * m.log((x2 + x3 + 0.03) / (0.07 * x2 + x3 + 0.03))
        + 290.0 * m.log((x3 + 0.03) / (0.13 * x3 + 0.03))
    )


def _hs68_69(a, b, d, nn):
    def f(x, m):
        e = m.exp(x[0]) - 1.0
        return (a * nn - (b * e - x[2]) * x[3] / (e + x[3])) / x[0]

    def eq(x, m):
        r = d * math.sqrt(nn)
        return m.vec(
            [
                x[2] - 2.0 * _phi(-x[1], m),
                x[3] - _phi(-x[1] + r, m) - _phi(-x[1] - r, m),
            ]
        )

    return f, eq


def _hs74_75(a):
    def f(x, m):
        return 3.0 * x[0] + 1e-6 * x[0] ** 3 + 2.0 * x[1] + (2e-6 / 3.0) * x[1] ** 3

    def eq(x, m):
        return m.vec(
            [
                1000.0 * m.sin(-x[2] - 0.25) + 1000.0 * m.sin(-x[3] - 0.25) + 894.8 - x[0],
                1000.0 * m.sin(x[2] - 0.25) + 1000.0 * m.sin(x[2] - x[3] - 0.25) + 894.8 - x[1],
                1000.0 * m.sin(x[3] - 0.25) + 1000.0 * m.sin(x[3] - x[2] - 0.25) + 1294.8,
            ]
        )

    def ineq(x, m):
        return m.vec([x[3] - x[2] + a, x[2] - x[3] + a])

    return f, eq, ineq


def _hs80_eq(x, m):
    return m.vec(
        [
            x[0] ** 2 + x[1] ** 2 + x[2] ** 2 + x[3] ** 2 + x[4] ** 2 - 10.0,
            x[1] * x[2] - 5.0 * x[3] * x[4],
            x[0] ** 3 + x[1] ** 3 + 1.0,
        ]
    )


_HS84_A = (
    -24345.0,
    -8720288.849,
    150512.5253,
    -156.6950325,
    476470.3222,
    729482.8271,
    -145421.402,
    2931.1506,
    -40.427932,
    5106.192,
    15711.36,
    -155011.1084,
    4360.53352,
    12.9492344,
    10236.884,
    13176.786,
    -326669.5104,
    7390.68412,
    -27.8986976,
    16643.076,
    30988.146,
)


def _hs84_rows(x):
    a = _HS84_A
    x1 = x[0]
    return [
        x1 * (a[6 + 5 * k] + a[7 + 5 * k] * x[1] + a[8 + 5 * k] * x[2] + a[9 + 5 * k] * x[3])
        + a[10 + 5 * k] * x1 * x[4]
        for k in range(3)
    ]


# HS86 and HS117 share these data (Colville's problem 2 and its dual)
_C86 = (
    (30.0, -20.0, -10.0, 32.0, -10.0),
    (-20.0, 39.0, -6.0, -31.0, 32.0),
    (-10.0, -6.0, 10.0, -6.0, -10.0),
    (32.0, -31.0, -6.0, 39.0, -20.0),
    (-10.0, 32.0, -10.0, -20.0, 30.0),
)
_D86 = (4.0, 8.0, 10.0, 6.0, 2.0)
_E86 = (-15.0, -27.0, -36.0, -18.0, -12.0)
_A86 = (
    (-16.0, 2.0, 0.0, 1.0, 0.0),
    (0.0, -2.0, 0.0, 4.0, 2.0),
    (-3.5, 0.0, 2.0, 0.0, 0.0),
    (0.0, -2.0, 0.0, -4.0, -1.0),
    (0.0, -9.0, -2.0, 1.0, -2.8),
    (2.0, 0.0, -4.0, 0.0, 0.0),
    (-1.0, -1.0, -1.0, -1.0, -1.0),
    (-1.0, -2.0, -3.0, -2.0, -1.0),
    (1.0, 2.0, 3.0, 4.0, 5.0),
    (1.0, 1.0, 1.0, 1.0, 1.0),
)
_B86 = (-40.0, -2.0, -0.25, -4.0, -4.0, -1.0, -40.0, -60.0, 5.0, 1.0)


def _hs86(x, m):
    return (
        sum(_E86[j] * x[j] for j in range(5))
        + sum(_C86[i][j] * x[i] * x[j] for i in range(5) for j in range(5))
        + sum(_D86[j] * x[j] ** 3 for j in range(5))
    )


def _hs117(x, m):
    w = [x[10 + j] for j in range(5)]
    return (
        -sum(_B86[i] * x[i] for i in range(10))
        + sum(_C86[k][j] * w[k] * w[j] for k in range(5) for j in range(5))
        + 2.0 * sum(_D86[j] * w[j] ** 3 for j in range(5))
    )


def _hs117_ineq(x, m):
    w = [x[10 + j] for j in range(5)]
    return m.vec(
        [
            2.0 * sum(_C86[k][j] * w[k] for k in range(5))
            + 3.0 * _D86[j] * w[j] ** 2
            + _E86[j]
            - sum(_A86[k][j] * x[k] for k in range(10))
            for j in range(5)
        ]
    )


def _hs95_98(b):
    def ineq(x, m):
        x1, x2, x3, x4, x5, x6 = (x[i] for i in range(6))
        return m.vec(
            [
                17.1 * x1
                + 38.2 * x2
                + 204.2 * x3
                + 212.3 * x4
                + 623.4 * x5
                + 1495.5 * x6
                - 169.0 * x1 * x3
                - 3580.0 * x3 * x5
                - 3810.0 * x4 * x5
                - 18500.0 * x4 * x6
                - 24300.0 * x5 * x6
                - b[0],
                17.9 * x1
                + 36.8 * x2
                + 113.9 * x3
                + 169.7 * x4
                + 337.8 * x5
                + 1385.2 * x6
                - 139.0 * x1 * x3
                - 2450.0 * x4 * x5
                - 16600.0 * x4 * x6
                - 17200.0 * x5 * x6
                - b[1],
                -273.0 * x2 - 70.0 * x4 - 819.0 * x5 + 26000.0 * x4 * x5 - b[2],
                159.9 * x1
                - 311.0 * x2
                + 587.0 * x4
                + 391.0 * x5
                + 2198.0 * x6
                - 14000.0 * x1 * x6
                - b[3],
            ]
        )

    return ineq


def _hs95_f(x, m):
    return 4.3 * x[0] + 31.8 * x[1] + 63.3 * x[2] + 15.8 * x[3] + 68.5 * x[4] + 4.7 * x[5]


_HS95_UP = (0.31, 0.046, 0.068, 0.042, 0.028, 0.0134)

_HS99_A = (0.0, 50.0, 50.0, 75.0, 75.0, 75.0, 100.0, 100.0)
_HS99_T = (0.0, 25.0, 50.0, 100.0, 150.0, 200.0, 290.0, 380.0)


def _hs99_rqs(x, m):
    r = q = s = 0.0
    for i in range(1, 8):
        dt, a = _HS99_T[i] - _HS99_T[i - 1], _HS99_A[i]
        r = r + a * dt * m.cos(x[i - 1])
        q = q + 0.5 * dt**2 * (a * m.sin(x[i - 1]) - 32.0) + dt * s
        s = s + dt * (a * m.sin(x[i - 1]) - 32.0)
    return r, q, s


def _mono(c, x, powers, m):
    """``c * prod x_i ** p_i`` over the nonzero powers (positive x)."""
    out = c
    for i, p in enumerate(powers):
        if p == 1.0:
            out = out * x[i]
        elif p != 0.0:
            out = out * _pw(x[i], p, m)
    return out


def _hs101_103(a7):
    terms = (
        (10.0, (1.0, -1.0, 0.0, 2.0, 0.0, -3.0, a7)),
        (15.0, (-1.0, -2.0, 1.0, 1.0, -1.0, 0.0, -0.5)),
        (20.0, (-2.0, 1.0, 0.0, -1.0, -2.0, 1.0, 0.0)),
        (25.0, (2.0, 2.0, -1.0, 0.0, 0.5, -2.0, 1.0)),
    )
    rows = (
        (
            (0.5, (0.5, 0.0, -1.0, 0.0, 0.0, -2.0, 1.0)),
            (0.7, (3.0, 1.0, -2.0, 0.0, 0.0, 1.0, 0.5)),
            (0.2, (0.0, -1.0, 1.0, -0.5, 0.0, 2.0 / 3.0, 0.25)),
        ),
        (
            (1.3, (-0.5, 1.0, -1.0, 0.0, -1.0, 1.0, 0.0)),
            (0.8, (0.0, 0.0, 1.0, -1.0, -1.0, 2.0, 0.0)),
            (3.1, (-1.0, 0.5, 0.0, -2.0, -1.0, 1.0 / 3.0, 0.0)),
        ),
        (
            (2.0, (1.0, 0.0, -1.5, 0.0, 1.0, -1.0, 1.0 / 3.0)),
            (0.1, (0.0, 1.0, -0.5, 0.0, 1.0, -1.0, -0.5)),
            (1.0, (-1.0, 1.0, 0.5, 0.0, 1.0, 0.0, 0.0)),
            (0.65, (0.0, -2.0, 1.0, 0.0, 1.0, -1.0, 1.0)),
        ),
        (
            (0.2, (-2.0, 1.0, 0.0, -1.0, 0.5, 0.0, 1.0 / 3.0)),
            (0.3, (0.5, 2.0, 1.0, 1.0 / 3.0, -2.0 / 3.0, 0.0, 0.25)),
            (0.4, (-3.0, -2.0, 1.0, 0.0, 1.0, 0.0, 0.75)),
            (0.5, (0.0, 0.0, -2.0, 1.0, 0.0, 0.0, 0.5)),
        ),
    )

    def f(x, m):
        return sum(_mono(c, x, p, m) for c, p in terms)

    def ineq(x, m):
        g = [1.0 - sum(_mono(c, x, p, m) for c, p in row) for row in rows]
        fx = f(x, m)
        return m.vec(g + [fx - 100.0, 3000.0 - fx])

    return f, ineq


def _hs104_f(x, m):
    return 0.4 * _pw(x[0] / x[6], 0.67, m) + 0.4 * _pw(x[1] / x[7], 0.67, m) + 10.0 - x[0] - x[1]


def _hs104_ineq(x, m):
    fx = _hs104_f(x, m)
    return m.vec(
        [
            1.0 - 0.0588 * x[4] * x[6] - 0.1 * x[0],
            1.0 - 0.0588 * x[5] * x[7] - 0.1 * x[0] - 0.1 * x[1],
            1.0
            - 4.0 * x[2] / x[4]
            - 2.0 * _pw(x[2], -0.71, m) / x[4]
            - 0.0588 * _pw(x[2], -1.3, m) * x[6],
            1.0
            - 4.0 * x[3] / x[5]
            - 2.0 * _pw(x[3], -0.71, m) / x[5]
            - 0.0588 * _pw(x[3], -1.3, m) * x[7],
            fx - 1.0,
            4.2 - fx,
        ]
    )


def _hs106_ineq(x, m):
    x1, x2, x3, x4, x5, x6, x7, x8 = (x[i] for i in range(8))
    return m.vec(
        [
            1.0 - 0.0025 * (x4 + x6),
            1.0 - 0.0025 * (x5 + x7 - x4),
            1.0 - 0.01 * (x8 - x5),
            x1 * x6 - 833.33252 * x4 - 100.0 * x1 + 83333.333,
            x2 * x7 - 1250.0 * x5 - x2 * x4 + 1250.0 * x4,
            x3 * x8 - 1250000.0 - x3 * x5 + 2500.0 * x5,
        ]
    )


def _hs107_eq(x, m):
    c = 48.4 / 50.176 * math.sin(0.25)
    d = 48.4 / 50.176 * math.cos(0.25)
    y1, y2, y3, y4 = m.sin(x[7]), m.cos(x[7]), m.sin(x[8]), m.cos(x[8])
    y5, y6 = m.sin(x[7] - x[8]), m.cos(x[7] - x[8])
    v5, v6, v7 = x[4], x[5], x[6]
    return m.vec(
        [
            0.4
            - x[0]
            + 2.0 * c * v5**2
            - v5 * v6 * (d * y1 + c * y2)
            - v5 * v7 * (d * y3 + c * y4),
            0.4
            - x[1]
            + 2.0 * c * v6**2
            + v5 * v6 * (d * y1 - c * y2)
            + v6 * v7 * (d * y5 - c * y6),
            0.8 + 2.0 * c * v7**2 + v5 * v7 * (d * y3 - c * y4) - v6 * v7 * (d * y5 + c * y6),
            0.2
            - x[2]
            + 2.0 * d * v5**2
            + v5 * v6 * (c * y1 - d * y2)
            + v5 * v7 * (c * y3 - d * y4),
            0.2
            - x[3]
            + 2.0 * d * v6**2
            - v5 * v6 * (c * y1 + d * y2)
            - v6 * v7 * (c * y5 + d * y6),
            -0.337 + 2.0 * d * v7**2 - v5 * v7 * (c * y3 + d * y4) + v6 * v7 * (c * y5 - d * y6),
        ]
    )


def _hs108_ineq(x, m):
    x1, x2, x3, x4, x5, x6, x7, x8, x9 = (x[i] for i in range(9))
    return m.vec(
        [
            1.0 - x3**2 - x4**2,
            1.0 - x9**2,
            1.0 - x5**2 - x6**2,
            1.0 - x1**2 - (x2 - x9) ** 2,
            1.0 - (x1 - x5) ** 2 - (x2 - x6) ** 2,
            1.0 - (x1 - x7) ** 2 - (x2 - x8) ** 2,
            1.0 - (x3 - x5) ** 2 - (x4 - x6) ** 2,
            1.0 - (x3 - x7) ** 2 - (x4 - x8) ** 2,
            1.0 - x7**2 - (x8 - x9) ** 2,
            x1 * x4 - x2 * x3,
            x3 * x9,
            -x5 * x9,
            x5 * x8 - x6 * x7,
        ]
    )


def _hs109_eq(x, m):
    a, b, c = 50.176, math.sin(0.25), math.cos(0.25)
    x1, x2, x3, x4, x5, x6, x7, x8, x9 = (x[i] for i in range(9))
    return m.vec(
        [
            x5 * x6 * m.sin(-x3 - 0.25)
            + x5 * x7 * m.sin(-x4 - 0.25)
            + 2.0 * b * x5**2
            - a * x1
            + 400.0 * a,
            x5 * x6 * m.sin(x3 - 0.25)
            + x6 * x7 * m.sin(x3 - x4 - 0.25)
            + 2.0 * b * x6**2
            - a * x2
            + 400.0 * a,
            x5 * x7 * m.sin(x4 - 0.25)
            + x6 * x7 * m.sin(x4 - x3 - 0.25)
            + 2.0 * b * x7**2
            + 881.779 * a,
            a * x8
            + x5 * x6 * m.cos(-x3 - 0.25)
            + x5 * x7 * m.cos(-x4 - 0.25)
            - 200.0 * a
            - 2.0 * c * x5**2
            + 0.7533e-3 * a * x5**2,
            a * x9
            + x5 * x6 * m.cos(x3 - 0.25)
            + x6 * x7 * m.cos(x3 - x4 - 0.25)
            - 200.0 * a
            - 2.0 * c * x6**2
            + 0.7533e-3 * a * x6**2,
            x5 * x7 * m.cos(x4 - 0.25)
            + x6 * x7 * m.cos(x4 - x3 - 0.25)
            - 2.0 * c * x7**2
            - 22.938 * a
            + 0.7533e-3 * a * x7**2,
        ]
    )


_HS111_C = (-6.089, -17.164, -34.054, -5.914, -24.721, -14.986, -24.1, -10.708, -26.662, -22.179)


def _hs111(x, m):
    e = [m.exp(x[j]) for j in range(10)]
    lse = m.log(sum(e))
    return sum(e[j] * (_HS111_C[j] + x[j] - lse) for j in range(10))


def _hs111_eq(x, m):
    e = [m.exp(x[j]) for j in range(10)]
    return m.vec(
        [
            e[0] + 2.0 * e[1] + 2.0 * e[2] + e[5] + e[9] - 2.0,
            e[3] + 2.0 * e[4] + e[5] + e[6] - 1.0,
            e[2] + e[6] + e[7] + 2.0 * e[8] + e[9] - 1.0,
        ]
    )


def _hs112(x, m):
    total = sum(x[j] for j in range(10))
    return sum(x[j] * (_HS111_C[j] + m.log(x[j] / total)) for j in range(10))


def _hs112_eq(x, m):
    return m.vec(
        [
            x[0] + 2.0 * x[1] + 2.0 * x[2] + x[5] + x[9] - 2.0,
            x[3] + 2.0 * x[4] + x[5] + x[6] - 1.0,
            x[2] + x[6] + x[7] + 2.0 * x[8] + x[9] - 1.0,
        ]
    )


def _hs113(x, m):
    x1, x2, x3, x4, x5, x6, x7, x8, x9, x10 = (x[i] for i in range(10))
    return (
        x1**2
        + x2**2
        + x1 * x2
        - 14.0 * x1
        - 16.0 * x2
        + (x3 - 10.0) ** 2
        + 4.0 * (x4 - 5.0) ** 2
        + (x5 - 3.0) ** 2
        + 2.0 * (x6 - 1.0) ** 2
        + 5.0 * x7**2
        + 7.0 * (x8 - 11.0) ** 2
        + 2.0 * (x9 - 10.0) ** 2
        + (x10 - 7.0) ** 2
        + 45.0
    )


def _hs113_ineq(x, m):
    x1, x2, x3, x4, x5, x6, x7, x8, x9, x10 = (x[i] for i in range(10))
    return m.vec(
        [
            105.0 - 4.0 * x1 - 5.0 * x2 + 3.0 * x7 - 9.0 * x8,
            -10.0 * x1 + 8.0 * x2 + 17.0 * x7 - 2.0 * x8,
            8.0 * x1 - 2.0 * x2 - 5.0 * x9 + 2.0 * x10 + 12.0,
            -3.0 * (x1 - 2.0) ** 2 - 4.0 * (x2 - 3.0) ** 2 - 2.0 * x3**2 + 7.0 * x4 + 120.0,
            -5.0 * x1**2 - 8.0 * x2 - (x3 - 6.0) ** 2 + 2.0 * x4 + 40.0,
            -0.5 * (x1 - 8.0) ** 2 - 2.0 * (x2 - 4.0) ** 2 - 3.0 * x5**2 + x6 + 30.0,
            -(x1**2) - 2.0 * (x2 - 2.0) ** 2 + 2.0 * x1 * x2 - 14.0 * x5 + 6.0 * x6,
            3.0 * x1 - 6.0 * x2 - 12.0 * (x9 - 8.0) ** 2 + 7.0 * x10,
        ]
    )


def _hs114_ineq(x, m):
    a, b = 0.99, 0.9
    x1, x4, x6, x7, x8, x9, x10 = x[0], x[3], x[5], x[6], x[7], x[8], x[9]
    g1 = 35.82 - 0.222 * x10 - b * x9
    g2 = -133.0 + 3.0 * x7 - a * x10
    g5 = 1.12 * x1 + 0.13167 * x1 * x8 - 0.00667 * x1 * x8**2 - a * x4
    g6 = 57.425 + 1.098 * x8 - 0.038 * x8**2 + 0.325 * x6 - a * x7
    return m.vec(
        [
            g1,
            g2,
            -g1 + x9 * (1.0 / b - b),
            -g2 + (1.0 / a - a) * x10,
            g5,
            g6,
            -g5 + (1.0 / a - a) * x4,
            -g6 + (1.0 / a - a) * x7,
        ]
    )


def _hs114_eq(x, m):
    x1, x2, x3, x4, x5, x6, x8, x9 = x[0], x[1], x[2], x[3], x[4], x[5], x[7], x[8]
    return m.vec(
        [
            1.22 * x4 - x1 - x5,
            98000.0 * x3 / (x4 * x9 + 1000.0 * x3) - x6,
            (x2 + x5) / x1 - x8,
        ]
    )


def _hs116_ineq(x, m):
    a, b, c, d, e, f = 0.002, 1.262626, 1.231059, 0.03475, 0.975, 0.00975
    x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11, x12, x13 = (x[i] for i in range(13))
    return m.vec(
        [
            x3 - x2,
            x2 - x1,
            1.0 - a * x7 + a * x8,
            x11 + x12 + x13 - 50.0,
            250.0 - x11 - x12 - x13,
            x13 - b * x10 + c * x3 * x10,
            x5 - d * x2 - e * x2 * x5 + f * x2**2,
            x6 - d * x3 - e * x3 * x6 + f * x3**2,
            x4 - d * x1 - e * x1 * x4 + f * x1**2,
            x12 - b * x9 + c * x2 * x9,
            x11 - b * x8 + c * x1 * x8,
            x5 * x7 - x1 * x8 - x4 * x7 + x4 * x8,
            1.0 - a * (x2 * x9 + x5 * x8 - x1 * x8 - x6 * x9) - x5 - x6,
            x2 * x9 - x3 * x10 - x6 * x9 - 500.0 * x2 + 500.0 * x6 + x2 * x10,
            x2 - 0.9 - a * (x2 * x10 - x3 * x10),
        ]
    )


def _hs118(x, m):
    return sum(
        2.3 * x[3 * k]
        + 1e-4 * x[3 * k] ** 2
        + 1.7 * x[3 * k + 1]
        + 1e-4 * x[3 * k + 1] ** 2
        + 2.2 * x[3 * k + 2]
        + 1.5e-4 * x[3 * k + 2] ** 2
        for k in range(5)
    )


def _hs118_ineq(x, m):
    rows = []
    for j in range(1, 5):
        rows += [
            x[3 * j] - x[3 * j - 3] + 7.0,
            6.0 - x[3 * j] + x[3 * j - 3],
            x[3 * j + 1] - x[3 * j - 2] + 7.0,
            7.0 - x[3 * j + 1] + x[3 * j - 2],
            x[3 * j + 2] - x[3 * j - 1] + 7.0,
            6.0 - x[3 * j + 2] + x[3 * j - 1],
        ]
    rows += [
        x[3 * k] + x[3 * k + 1] + x[3 * k + 2] - r
        for k, r in enumerate((60.0, 50.0, 70.0, 85.0, 100.0))
    ]
    return m.vec(rows)


# HS119: the objective's pattern a_ij (1 where listed), the constraint matrix
# b (rows i, the nonzero columns j: value) and right-hand side c
_HS119_A = {
    1: (1, 4, 7, 8, 16),
    2: (2, 3, 7, 10),
    3: (3, 7, 9, 10, 14),
    4: (4, 7, 11, 15),
    5: (5, 6, 10, 12, 16),
    6: (6, 8, 15),
    7: (7, 11, 13),
    8: (8, 10, 15),
    9: (9, 12, 16),
    10: (10, 14),
    11: (11, 13),
    12: (12, 14),
    13: (13, 14),
    14: (14,),
    15: (15,),
    16: (16,),
}
_HS119_B = (
    {1: 0.22, 2: 0.20, 3: 0.19, 4: 0.25, 5: 0.15, 6: 0.11, 7: 0.12, 8: 0.13, 9: 1.0},
    {1: -1.46, 3: -1.30, 4: 1.82, 5: -1.15, 7: 0.80, 10: 1.0},
    {1: 1.29, 2: -0.89, 5: -1.16, 6: -0.96, 8: -0.49, 11: 1.0},
    {1: -1.10, 2: -1.06, 3: 0.95, 4: -0.54, 6: -1.78, 7: -0.41, 12: 1.0},
    {4: -1.43, 5: 1.51, 6: 0.59, 7: -0.33, 8: -0.43, 13: 1.0},
    {2: -1.72, 3: -0.33, 5: 1.62, 6: 1.24, 7: 0.21, 8: -0.26, 14: 1.0},
    {1: 1.12, 4: 0.31, 7: 1.12, 9: -0.36, 15: 1.0},
    {2: 0.45, 3: 0.26, 4: -1.10, 5: 0.58, 7: -1.03, 8: 0.10, 16: 1.0},
)
_HS119_C = (2.5, 1.1, -3.1, -3.5, 1.3, 2.1, 2.3, -1.5)


def _hs119(x, m):
    q = [x[i] ** 2 + x[i] + 1.0 for i in range(16)]
    return sum(q[i - 1] * q[j - 1] for i, js in _HS119_A.items() for j in js)


def _hs119_eq(x, m):
    return m.vec(
        [
            sum(v * x[j - 1] for j, v in row.items()) - c
            for row, c in zip(_HS119_B, _HS119_C, strict=True)
        ]
    )


_F68, _EQ68 = _hs68_69(1e-4, 1.0, 1.0, 24.0)
_F69, _EQ69 = _hs68_69(0.1, 1000.0, 1.0, 4.0)
_F74, _EQ74, _IN74 = _hs74_75(0.55)
_F75, _EQ75, _IN75 = _hs74_75(0.48)
_F101, _IN101 = _hs101_103(-0.25)
_F102, _IN102 = _hs101_103(0.125)
_F103, _IN103 = _hs101_103(0.5)

# The rest of the published collection that can be written down from its
# statements.  Left out: HS58 (the sign of its first constraint is not
# certain here); HS59 and HS70 (as transcribed, their objectives give
# -7.80278 and 0.010782 at the published x*, not the published f*: a
# coefficient is not reproduced exactly); HS67 and HS85 (functions computed
# by an internal iterative procedure); HS87 (a piecewise objective);
# HS88-HS92 (functions through the roots of tan(mu) = mu, summed to
# convergence); HS105 (a table of 235 observations).  HS82, HS94 and HS115
# do not exist.
EXTENDED = [
    # Hock & Schittkowski 1981, problem 2 (the published x* = (1.2243707, 1.5)
    # gives this f; the other local minimum, near x1 = -1.22, has 4.9412293)
    HS(2, "bounds", rosen, (-2.0, 1.0), 0.0504261879, lower=(-INF, 1.5), f_local=(4.9412293,)),
    # Hock & Schittkowski 1981, problem 8 (constant objective)
    HS(
        8,
        "eq",
        lambda x, m: 0.0 * x[0] - 1.0,
        (2.0, 1.0),
        -1.0,
        eq=lambda x, m: m.vec([x[0] ** 2 + x[1] ** 2 - 25.0, x[0] * x[1] - 9.0]),
    ),
    # Hock & Schittkowski 1981, problem 25
    HS(
        25,
        "bounds",
        _hs25,
        (100.0, 12.5, 3.0),
        0.0,
        lower=(0.1, 0.0, 0.0),
        upper=(100.0, 25.6, 5.0),
    ),
    # Hock & Schittkowski 1981, problem 44
    HS(
        44,
        "ineq",
        lambda x, m: x[0] - x[1] - x[2] - x[0] * x[2] + x[0] * x[3] + x[1] * x[2] - x[1] * x[3],
        (0.0, 0.0, 0.0, 0.0),
        -15.0,
        ineq=lambda x, m: m.vec(
            [
                8.0 - x[0] - 2.0 * x[1],
                12.0 - 4.0 * x[0] - x[1],
                12.0 - 3.0 * x[0] - 4.0 * x[1],
                8.0 - 2.0 * x[2] - x[3],
                8.0 - x[2] - 2.0 * x[3],
                5.0 - x[2] - x[3],
            ]
        ),
        lower=(0.0,) * 4,
        f_local=(-13.0,),  # a vertex where IPOPT ends
    ),
    # Hock & Schittkowski 1981, problem 47
    HS(
        47,
        "eq",
        lambda x, m: (
            (x[0] - x[1]) ** 2 + (x[1] - x[2]) ** 3 + (x[2] - x[3]) ** 4 + (x[3] - x[4]) ** 4
        ),
        (2.0, S2, -1.0, 2.0 - S2, 0.5),
        0.0,
        eq=lambda x, m: m.vec(
            [
                x[0] + x[1] ** 2 + x[2] ** 3 - 3.0,
                x[1] - x[2] ** 2 + x[3] - 1.0,
                x[0] * x[4] - 1.0,
            ]
        ),
    ),
    # Hock & Schittkowski 1981, problem 49 (singular Hessian at the solution)
    HS(
        49,
        "degenerate",
        lambda x, m: (x[0] - x[1]) ** 2 + (x[2] - 1.0) ** 2 + (x[3] - 1.0) ** 4 + (x[4] - 1.0) ** 6,
        (10.0, 7.0, 2.0, -3.0, 0.8),
        0.0,
        eq=lambda x, m: m.vec([x[0] + x[1] + x[2] + 4.0 * x[3] - 7.0, x[2] + 5.0 * x[4] - 6.0]),
    ),
    # Hock & Schittkowski 1981, problem 54
    HS(
        54,
        "mixed",
        lambda x, m: (
            -m.exp(
                -0.5
                * (
                    (
                        (x[0] - 1e4) ** 2 / 6.4e7
                        + (x[0] - 1e4) * (x[1] - 1.0) / 2e4
                        + (x[1] - 1.0) ** 2
                    )
                    / 0.96
                    + (x[2] - 2e6) ** 2 / 4.9e13
                    + (x[3] - 10.0) ** 2 / 2.5e3
                    + (x[4] - 1e-3) ** 2 / 2.5e-3
                    + (x[5] - 1e8) ** 2 / 2.5e17
                )
            )
        ),
        (6e3, 1.5, 4e6, 2.0, 3e-3, 5e7),
        -math.exp(-27.0 / 280.0),
        eq=lambda x, m: m.vec([x[0] + 4e3 * x[1] - 1.76e4]),
        lower=(0.0, -10.0, 0.0, 0.0, -1.0, 0.0),
        upper=(2e4, 10.0, 1e7, 20.0, 1.0, 2e8),
    ),
    # Hock & Schittkowski 1981, problem 55
    HS(
        55,
        "mixed",
        lambda x, m: x[0] + 2.0 * x[1] + 4.0 * x[4] + m.exp(x[0] * x[3]),
        (1.0, 2.0, 0.0, 0.0, 0.0, 2.0),
        19.0 / 3.0,
        eq=lambda x, m: m.vec(
            [
                x[0] + 2.0 * x[1] + 5.0 * x[4] - 6.0,
                x[0] + x[1] + x[2] - 3.0,
                x[3] + x[4] + x[5] - 2.0,
                x[0] + x[3] - 1.0,
                x[1] + x[4] - 2.0,
                x[2] + x[5] - 2.0,
            ]
        ),
        lower=(0.0,) * 6,
        upper=(1.0, INF, INF, 1.0, INF, INF),
        f_local=(20.0 / 3.0,),  # the vertex x1 = 1, x4 = 0, where IPOPT ends
    ),
    # Hock & Schittkowski 1981, problem 56
    HS(
        56,
        "eq",
        lambda x, m: -x[0] * x[1] * x[2],
        (1.0, 1.0, 1.0)
        + (math.asin(math.sqrt(1.0 / 4.2)),) * 3
        + (math.asin(math.sqrt(5.0 / 7.2)),),
        -3.456,
        eq=lambda x, m: m.vec(
            [
                x[0] - 4.2 * m.sin(x[3]) ** 2,
                x[1] - 4.2 * m.sin(x[4]) ** 2,
                x[2] - 4.2 * m.sin(x[5]) ** 2,
                x[0] + 2.0 * x[1] + 2.0 * x[2] - 7.2 * m.sin(x[6]) ** 2,
            ]
        ),
    ),
    # Hock & Schittkowski 1981, problem 57
    HS(
        57,
        "ineq",
        _hs57,
        (0.42, 5.0),
        0.02845966972,
        ineq=lambda x, m: m.vec([0.49 * x[1] - x[0] * x[1] - 0.09]),
        lower=(0.4, -4.0),
        f_local=(0.030647619,),  # where IPOPT ends
    ),
    # Hock & Schittkowski 1981, problem 60
    HS(
        60,
        "mixed",
        lambda x, m: (x[0] - 1.0) ** 2 + (x[0] - x[1]) ** 2 + (x[1] - x[2]) ** 4,
        (2.0, 2.0, 2.0),
        0.03256820025,
        eq=lambda x, m: m.vec([x[0] * (1.0 + x[1] ** 2) + x[2] ** 4 - 4.0 - 3.0 * S2]),
        lower=(-10.0,) * 3,
        upper=(10.0,) * 3,
    ),
    # Hock & Schittkowski 1981, problem 61
    HS(
        61,
        "eq",
        lambda x, m: (
            4.0 * x[0] ** 2
            + 2.0 * x[1] ** 2
            + 2.0 * x[2] ** 2
            - 33.0 * x[0]
            + 16.0 * x[1]
            - 24.0 * x[2]
        ),
        (0.0, 0.0, 0.0),
        -143.6461422,
        eq=lambda x, m: m.vec([3.0 * x[0] - 2.0 * x[1] ** 2 - 7.0, 4.0 * x[0] - x[2] ** 2 - 11.0]),
    ),
    # Hock & Schittkowski 1981, problem 62
    HS(
        62,
        "mixed",
        _hs62,
        (0.7, 0.2, 0.1),
        -26272.51448,
        eq=lambda x, m: m.vec([x[0] + x[1] + x[2] - 1.0]),
        lower=(0.0,) * 3,
        upper=(1.0,) * 3,
    ),
    # Hock & Schittkowski 1981, problem 63
    HS(
        63,
        "mixed",
        lambda x, m: 1000.0 - x[0] ** 2 - 2.0 * x[1] ** 2 - x[2] ** 2 - x[0] * x[1] - x[0] * x[2],
        (2.0, 2.0, 2.0),
        961.7151721,
        eq=lambda x, m: m.vec(
            [
                8.0 * x[0] + 14.0 * x[1] + 7.0 * x[2] - 56.0,
                x[0] ** 2 + x[1] ** 2 + x[2] ** 2 - 25.0,
            ]
        ),
        lower=(0.0,) * 3,
    ),
    # Hock & Schittkowski 1981, problem 64
    HS(
        64,
        "ineq",
        lambda x, m: (
            5.0 * x[0]
            + 50000.0 / x[0]
            + 20.0 * x[1]
            + 72000.0 / x[1]
            + 10.0 * x[2]
            + 144000.0 / x[2]
        ),
        (1.0, 1.0, 1.0),
        6299.842428,
        ineq=lambda x, m: m.vec([1.0 - 4.0 / x[0] - 32.0 / x[1] - 120.0 / x[2]]),
        lower=(1e-5,) * 3,
    ),
    # Hock & Schittkowski 1981, problem 65
    HS(
        65,
        "ineq",
        lambda x, m: (x[0] - x[1]) ** 2 + (x[0] + x[1] - 10.0) ** 2 / 9.0 + (x[2] - 5.0) ** 2,
        (-5.0, 5.0, 0.0),
        0.9535288567,
        ineq=lambda x, m: m.vec([48.0 - x[0] ** 2 - x[1] ** 2 - x[2] ** 2]),
        lower=(-4.5, -4.5, -5.0),
        upper=(4.5, 4.5, 5.0),
    ),
    # Hock & Schittkowski 1981, problem 66
    HS(
        66,
        "ineq",
        lambda x, m: 0.2 * x[2] - 0.8 * x[0],
        (0.0, 1.05, 2.9),
        0.5181632741,
        ineq=lambda x, m: m.vec([x[1] - m.exp(x[0]), x[2] - m.exp(x[1])]),
        lower=(0.0, 0.0, 0.0),
        upper=(100.0, 100.0, 10.0),
    ),
    # Hock & Schittkowski 1981, problem 68
    HS(
        68,
        "mixed",
        _F68,
        (1.0, 1.0, 1.0, 1.0),
        -0.920425026,
        eq=_EQ68,
        lower=(1e-4, 0.0, 0.0, 0.0),
        upper=(100.0, 100.0, 2.0, 2.0),
    ),
    # Hock & Schittkowski 1981, problem 69
    HS(
        69,
        "mixed",
        _F69,
        (1.0, 1.0, 1.0, 1.0),
        -956.71288,
        eq=_EQ69,
        lower=(1e-4, 0.0, 0.0, 0.0),
        upper=(100.0, 100.0, 2.0, 2.0),
    ),
    # Hock & Schittkowski 1981, problem 72
    HS(
        72,
        "ineq",
        lambda x, m: 1.0 + x[0] + x[1] + x[2] + x[3],
        (1.0, 1.0, 1.0, 1.0),
        727.67937,
        ineq=lambda x, m: m.vec(
            [
                0.0401 - 4.0 / x[0] - 2.25 / x[1] - 1.0 / x[2] - 0.25 / x[3],
                0.010085 - 0.16 / x[0] - 0.36 / x[1] - 0.64 / x[2] - 0.64 / x[3],
            ]
        ),
        lower=(0.001,) * 4,
        upper=(4e5, 3e5, 2e5, 1e5),
    ),
    # Hock & Schittkowski 1981, problem 73
    HS(
        73,
        "mixed",
        lambda x, m: 24.55 * x[0] + 26.75 * x[1] + 39.0 * x[2] + 40.50 * x[3],
        (1.0, 1.0, 1.0, 1.0),
        29.894378,
        eq=lambda x, m: m.vec([x[0] + x[1] + x[2] + x[3] - 1.0]),
        ineq=lambda x, m: m.vec(
            [
                2.3 * x[0] + 5.6 * x[1] + 11.1 * x[2] + 1.3 * x[3] - 5.0,
                12.0 * x[0]
                + 11.9 * x[1]
                + 41.8 * x[2]
                + 52.1 * x[3]
                - 21.0
                - 1.645
                * m.sqrt(0.28 * x[0] ** 2 + 0.19 * x[1] ** 2 + 20.5 * x[2] ** 2 + 0.62 * x[3] ** 2),
            ]
        ),
        lower=(0.0,) * 4,
    ),
    # Hock & Schittkowski 1981, problem 74
    HS(
        74,
        "mixed",
        _F74,
        (0.0,) * 4,
        5126.4981,
        eq=_EQ74,
        ineq=_IN74,
        lower=(0.0, 0.0, -0.55, -0.55),
        upper=(1200.0, 1200.0, 0.55, 0.55),
    ),
    # Hock & Schittkowski 1981, problem 75
    HS(
        75,
        "mixed",
        _F75,
        (0.0,) * 4,
        5174.4129,
        eq=_EQ75,
        ineq=_IN75,
        lower=(0.0, 0.0, -0.48, -0.48),
        upper=(1200.0, 1200.0, 0.48, 0.48),
    ),
    # Hock & Schittkowski 1981, problem 77
    HS(
        77,
        "eq",
        lambda x, m: (
            (x[0] - 1.0) ** 2
            + (x[0] - x[1]) ** 2
            + (x[2] - 1.0) ** 2
            + (x[3] - 1.0) ** 4
            + (x[4] - 1.0) ** 6
        ),
        (2.0,) * 5,
        0.24150513,
        eq=lambda x, m: m.vec(
            [
                x[0] ** 2 * x[3] + m.sin(x[3] - x[4]) - 2.0 * S2,
                x[1] + x[2] ** 4 * x[3] ** 2 - 8.0 - S2,
            ]
        ),
    ),
    # Hock & Schittkowski 1981, problem 81
    HS(
        81,
        "mixed",
        lambda x, m: (
            m.exp(x[0] * x[1] * x[2] * x[3] * x[4]) - 0.5 * (x[0] ** 3 + x[1] ** 3 + 1.0) ** 2
        ),
        (-2.0, 2.0, 2.0, -1.0, -1.0),
        0.0539498478,
        eq=_hs80_eq,
        lower=(-2.3, -2.3, -3.2, -3.2, -3.2),
        upper=(2.3, 2.3, 3.2, 3.2, 3.2),
    ),
    # Hock & Schittkowski 1981, problem 83 (Colville's problem 3)
    HS(
        83,
        "ineq",
        lambda x, m: 5.3578547 * x[2] ** 2 + 0.8356891 * x[0] * x[4] + 37.293239 * x[0] - 40792.141,
        (78.0, 33.0, 27.0, 27.0, 27.0),
        -30665.53867,
        ineq=lambda x, m: _two_sided(
            m,
            [
                (
                    85.334407
                    + 0.0056858 * x[1] * x[4]
                    + 0.0006262 * x[0] * x[3]
                    - 0.0022053 * x[2] * x[4],
                    0.0,
                    92.0,
                ),
                (
                    80.51249
                    + 0.0071317 * x[1] * x[4]
                    + 0.0029955 * x[0] * x[1]
                    + 0.0021813 * x[2] ** 2,
                    90.0,
                    110.0,
                ),
                (
                    9.300961
                    + 0.0047026 * x[2] * x[4]
                    + 0.0012547 * x[0] * x[2]
                    + 0.0019085 * x[2] * x[3],
                    20.0,
                    25.0,
                ),
            ],
        ),
        lower=(78.0, 33.0, 27.0, 27.0, 27.0),
        upper=(102.0, 45.0, 45.0, 45.0, 45.0),
    ),
    # Hock & Schittkowski 1981, problem 84
    HS(
        84,
        "ineq",
        lambda x, m: (
            -_HS84_A[0]
            - _HS84_A[1] * x[0]
            - _HS84_A[2] * x[0] * x[1]
            - _HS84_A[3] * x[0] * x[2]
            - _HS84_A[4] * x[0] * x[3]
            - _HS84_A[5] * x[0] * x[4]
        ),
        (2.52, 2.0, 37.5, 9.25, 6.8),
        -5280335.133,
        ineq=lambda x, m: _two_sided(
            m, list(zip(_hs84_rows(x), (0.0,) * 3, (294000.0, 294000.0, 277200.0), strict=True))
        ),
        lower=(0.0, 1.2, 20.0, 9.0, 6.5),
        upper=(1000.0, 2.4, 60.0, 9.3, 7.0),
    ),
    # Hock & Schittkowski 1981, problem 86 (Colville's problem 1)
    HS(
        86,
        "ineq",
        _hs86,
        (0.0, 0.0, 0.0, 0.0, 1.0),
        -32.34867897,
        ineq=lambda x, m: m.vec(
            [
                sum(a * x[j] for j, a in enumerate(row)) - b
                for row, b in zip(_A86, _B86, strict=True)
            ]
        ),
        lower=(0.0,) * 5,
    ),
    # Hock & Schittkowski 1981, problem 93
    HS(
        93,
        "ineq",
        lambda x, m: (
            0.0204 * x[0] * x[3] * (x[0] + x[1] + x[2])
            + 0.0187 * x[1] * x[2] * (x[0] + 1.57 * x[1] + x[3])
            + 0.0607 * x[0] * x[3] * x[4] ** 2 * (x[0] + x[1] + x[2])
            + 0.0437 * x[1] * x[2] * x[5] ** 2 * (x[0] + 1.57 * x[1] + x[3])
        ),
        (5.54, 4.4, 12.02, 11.82, 0.702, 0.852),
        135.075961,
        ineq=lambda x, m: m.vec(
            [
                0.001 * x[0] * x[1] * x[2] * x[3] * x[4] * x[5] - 2.07,
                1.0
                - 0.00062 * x[0] * x[3] * x[4] ** 2 * (x[0] + x[1] + x[2])
                - 0.00058 * (x[0] + 1.57 * x[1] + x[3]) * x[1] * x[2] * x[5] ** 2,
            ]
        ),
        lower=(0.0,) * 6,
    ),
    # Hock & Schittkowski 1981, problems 95-98
    HS(
        95,
        "ineq",
        _hs95_f,
        (0.0,) * 6,
        0.015619514,
        ineq=_hs95_98((4.97, -1.88, -29.08, -78.02)),
        lower=(0.0,) * 6,
        upper=_HS95_UP,
    ),
    HS(
        96,
        "ineq",
        _hs95_f,
        (0.0,) * 6,
        0.015619514,
        ineq=_hs95_98((4.97, -1.88, -69.08, -118.02)),
        lower=(0.0,) * 6,
        upper=_HS95_UP,
    ),
    HS(
        97,
        "ineq",
        _hs95_f,
        (0.0,) * 6,
        3.135809,
        ineq=_hs95_98((32.97, 25.12, -29.08, -78.02)),
        lower=(0.0,) * 6,
        upper=_HS95_UP,
        f_local=(4.07124637,),  # HS98's local minimum, where jaxbiped.nlp ends
    ),
    HS(
        98,
        "ineq",
        _hs95_f,
        (0.0,) * 6,
        3.135809,
        ineq=_hs95_98((32.97, 25.12, -124.08, -173.02)),
        lower=(0.0,) * 6,
        upper=_HS95_UP,
        f_local=(4.07124637,),  # where both solvers end (IPOPT's relaxed bounds: 4.0712408)
    ),
    # Hock & Schittkowski 1981, problem 99
    HS(
        99,
        "mixed",
        lambda x, m: -(_hs99_rqs(x, m)[0] ** 2),
        (0.5,) * 7,
        -831079892.0,
        eq=lambda x, m: m.vec([_hs99_rqs(x, m)[1] - 1e5, _hs99_rqs(x, m)[2] - 1e3]),
        lower=(0.0,) * 7,
        upper=(1.58,) * 7,
    ),
    # Hock & Schittkowski 1981, problem 100
    HS(
        100,
        "ineq",
        lambda x, m: (
            (x[0] - 10.0) ** 2
            + 5.0 * (x[1] - 12.0) ** 2
            + x[2] ** 4
            + 3.0 * (x[3] - 11.0) ** 2
            + 10.0 * x[4] ** 6
            + 7.0 * x[5] ** 2
            + x[6] ** 4
            - 4.0 * x[5] * x[6]
            - 10.0 * x[5]
            - 8.0 * x[6]
        ),
        (1.0, 2.0, 0.0, 4.0, 0.0, 1.0, 1.0),
        680.6300573,
        ineq=lambda x, m: m.vec(
            [
                127.0 - 2.0 * x[0] ** 2 - 3.0 * x[1] ** 4 - x[2] - 4.0 * x[3] ** 2 - 5.0 * x[4],
                282.0 - 7.0 * x[0] - 3.0 * x[1] - 10.0 * x[2] ** 2 - x[3] + x[4],
                196.0 - 23.0 * x[0] - x[1] ** 2 - 6.0 * x[5] ** 2 + 8.0 * x[6],
                -4.0 * x[0] ** 2
                - x[1] ** 2
                + 3.0 * x[0] * x[1]
                - 2.0 * x[2] ** 2
                - 5.0 * x[5]
                + 11.0 * x[6],
            ]
        ),
    ),
    # Hock & Schittkowski 1981, problems 101-103 (posynomials; x7's exponent
    # in the first term of f differs)
    HS(
        101,
        "ineq",
        _F101,
        (6.0,) * 7,
        1809.76476,
        ineq=_IN101,
        lower=(0.1,) * 6 + (0.01,),
        upper=(10.0,) * 7,
    ),
    HS(
        102,
        "ineq",
        _F102,
        (6.0,) * 7,
        911.880571,
        ineq=_IN102,
        lower=(0.1,) * 6 + (0.01,),
        upper=(10.0,) * 7,
    ),
    HS(
        103,
        "ineq",
        _F103,
        (6.0,) * 7,
        543.667958,
        ineq=_IN103,
        lower=(0.1,) * 6 + (0.01,),
        upper=(10.0,) * 7,
    ),
    # Hock & Schittkowski 1981, problem 104
    HS(
        104,
        "ineq",
        _hs104_f,
        (6.0, 3.0, 0.4, 0.2, 6.0, 6.0, 1.0, 0.5),
        3.9511634396,
        ineq=_hs104_ineq,
        lower=(0.1,) * 8,
        upper=(10.0,) * 8,
    ),
    # Hock & Schittkowski 1981, problem 106
    HS(
        106,
        "ineq",
        lambda x, m: x[0] + x[1] + x[2],
        (5000.0, 5000.0, 5000.0, 200.0, 350.0, 150.0, 225.0, 425.0),
        7049.330923,
        ineq=_hs106_ineq,
        lower=(100.0, 1000.0, 1000.0, 10.0, 10.0, 10.0, 10.0, 10.0),
        upper=(10000.0, 10000.0, 10000.0, 1000.0, 1000.0, 1000.0, 1000.0, 1000.0),
    ),
    # Hock & Schittkowski 1981, problem 107
    HS(
        107,
        "mixed",
        lambda x, m: 3000.0 * x[0] + 1000.0 * x[0] ** 3 + 2000.0 * x[1] + 666.667 * x[1] ** 3,
        (0.8, 0.8, 0.2, 0.2, 1.0454, 1.0454, 1.0454, 0.0, 0.0),
        5055.01180,
        eq=_hs107_eq,
        lower=(0.0, 0.0, -INF, -INF, 0.90909, 0.90909, 0.90909, -INF, -INF),
        upper=(INF, INF, INF, INF, 1.0909, 1.0909, 1.0909, INF, INF),
    ),
    # Hock & Schittkowski 1981, problem 108
    HS(
        108,
        "ineq",
        lambda x, m: (
            -0.5
            * (x[0] * x[3] - x[1] * x[2] + x[2] * x[8] - x[4] * x[8] + x[4] * x[7] - x[5] * x[6])
        ),
        (1.0,) * 9,
        -0.5 * S3,
        ineq=_hs108_ineq,
        lower=(-INF,) * 8 + (0.0,),
        f_local=(-0.6749814346,),  # where IPOPT ends
    ),
    # Hock & Schittkowski 1981, problem 109
    HS(
        109,
        "mixed",
        lambda x, m: 3.0 * x[0] + 1e-6 * x[0] ** 3 + 2.0 * x[1] + 0.522074e-6 * x[1] ** 3,
        (0.0,) * 9,
        5362.06928,
        eq=_hs109_eq,
        ineq=lambda x, m: m.vec(
            [
                x[3] - x[2] + 0.55,
                x[2] - x[3] + 0.55,
                2250000.0 - x[0] ** 2 - x[7] ** 2,
                2250000.0 - x[1] ** 2 - x[8] ** 2,
            ]
        ),
        lower=(0.0, 0.0, -0.55, -0.55, 196.0, 196.0, 196.0, -400.0, -400.0),
        upper=(INF, INF, 0.55, 0.55, 252.0, 252.0, 252.0, 800.0, 800.0),
    ),
    # Hock & Schittkowski 1981, problem 110
    HS(
        110,
        "bounds",
        lambda x, m: (
            sum(m.log(x[i] - 2.0) ** 2 + m.log(10.0 - x[i]) ** 2 for i in range(10))
            - _pw(x[0] * x[1] * x[2] * x[3] * x[4] * x[5] * x[6] * x[7] * x[8] * x[9], 0.2, m)
        ),
        (9.0,) * 10,
        -45.77846971,
        lower=(2.001,) * 10,
        upper=(9.999,) * 10,
    ),
    # Hock & Schittkowski 1981, problem 111
    HS(
        111,
        "mixed",
        _hs111,
        (-2.3,) * 10,
        -47.76109026,
        eq=_hs111_eq,
        lower=(-100.0,) * 10,
        upper=(100.0,) * 10,
    ),
    # Hock & Schittkowski 1981, problem 112
    HS(112, "mixed", _hs112, (0.1,) * 10, -47.76109026, eq=_hs112_eq, lower=(1e-6,) * 10),
    # Hock & Schittkowski 1981, problem 113
    HS(
        113,
        "ineq",
        _hs113,
        (2.0, 3.0, 5.0, 5.0, 1.0, 2.0, 7.0, 3.0, 6.0, 10.0),
        24.3062091,
        ineq=_hs113_ineq,
    ),
    # Hock & Schittkowski 1981, problem 114 (alkylation process)
    HS(
        114,
        "mixed",
        lambda x, m: 5.04 * x[0] + 0.035 * x[1] + 10.0 * x[2] + 3.36 * x[4] - 0.063 * x[3] * x[6],
        (1745.0, 12000.0, 110.0, 3048.0, 1974.0, 89.2, 92.8, 8.0, 3.6, 145.0),
        -1768.80696,
        eq=_hs114_eq,
        ineq=_hs114_ineq,
        lower=(1e-5, 1e-5, 1e-5, 1e-5, 1e-5, 85.0, 90.0, 3.0, 1.2, 145.0),
        upper=(2000.0, 16000.0, 120.0, 5000.0, 2000.0, 93.0, 95.0, 12.0, 4.0, 162.0),
    ),
    # Hock & Schittkowski 1981, problem 116
    HS(
        116,
        "ineq",
        lambda x, m: x[10] + x[11] + x[12],
        (0.5, 0.8, 0.9, 0.1, 0.14, 0.5, 489.0, 80.0, 650.0, 450.0, 150.0, 150.0, 150.0),
        97.588409,
        ineq=_hs116_ineq,
        lower=(0.1, 0.1, 0.1, 1e-4, 0.1, 0.1, 0.1, 0.1, 500.0, 0.1, 1.0, 1e-4, 1e-4),
        upper=(1.0, 1.0, 1.0, 0.1, 0.9, 0.9, 1000.0, 1000.0, 1000.0, 500.0, 150.0, 150.0, 150.0),
    ),
    # Hock & Schittkowski 1981, problem 117 (the dual of Colville's problem 2)
    HS(
        117,
        "ineq",
        _hs117,
        (0.001,) * 6 + (60.0,) + (0.001,) * 8,
        32.34867897,
        ineq=_hs117_ineq,
        lower=(0.0,) * 15,
    ),
    # Hock & Schittkowski 1981, problem 118
    HS(
        118,
        "ineq",
        _hs118,
        (20.0, 55.0, 15.0) + (20.0, 60.0, 20.0) * 4,
        664.82045,
        ineq=_hs118_ineq,
        lower=(8.0, 43.0, 3.0) + (0.0,) * 12,
        upper=(21.0, 57.0, 16.0) + (90.0, 120.0, 60.0) * 4,
    ),
    # Hock & Schittkowski 1981, problem 119
    HS(
        119,
        "mixed",
        _hs119,
        (10.0,) * 16,
        244.899698,
        eq=_hs119_eq,
        lower=(0.0,) * 16,
        upper=(5.0,) * 16,
    ),
]


def _two_sided(m, rows):
    """``lo <= g <= up`` as the two inequalities ``g - lo >= 0``, ``up - g >= 0``."""
    out = []
    for g, lo, up in rows:
        out += [g - lo, up - g]
    return m.vec(out)


#: every problem, by number
ALL = sorted(PROBLEMS + HARD + EXTENDED, key=lambda p: p.number)
BY_NUMBER = {p.number: p for p in ALL}
