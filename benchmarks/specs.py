"""The gait problem the benchmarks and studies solve at a given knot count,
and the solver's view of it at a point."""

from __future__ import annotations

import importlib

import jax.numpy as jnp
import numpy as np

from jaxbiped.gait import GaitSpec
from jaxbiped.gait import transcription as tr

_opt = importlib.import_module("jaxbiped.gait.optimize")


def scaled_spec(knots: int) -> GaitSpec:
    """`GaitSpec()` at N = 60; at other N, the clearance exemption of 5 of 60
    knots at each end scaled to N (at least 1)."""
    if knots == 60:
        return GaitSpec()
    return GaitSpec(knots=knots, exempt=max(1, round(5 * knots / 60)))


def baseline_spec(knots: int) -> GaitSpec:
    """The problem the CasADi/IPOPT baseline solves at N knots: its clearance
    exemption is 5 knots at each end at every N."""
    return GaitSpec(knots=knots, exempt=5)


def solver_functions(spec: GaitSpec, params, traj, seed=0):
    """The functions the interior-point solver differentiates, at the final
    COT stage's weights: ``(S, z, c, lag)`` with ``S`` the problem's
    `BlockStructure`, ``z = (x, s)`` at `traj` with the slacks at the
    inequalities' values, ``c(z) = [eq; ineq - s]`` and ``lag(z)`` its
    Lagrangian with seeded random multipliers (jaxbiped's internals: the
    gait solver's problem builders)."""
    S = _opt.solver_options(spec).derivatives.structure
    key = _opt.static_key(spec)
    _, fun, _, _ = _opt.problem_functions(key)
    pair = _opt.constraint_function(key)
    data = tr.GaitData.make(params, spec)
    w = jnp.array([0.0, 1.0, 0.01])
    x = tr.flatten(traj)
    z = jnp.concatenate([x, pair(x, data, w)[1]])
    y = jnp.asarray(np.random.default_rng(seed).normal(size=S.m))

    def c(z):
        e, i = pair(z[: S.n], data, w)
        return jnp.concatenate([e, i - z[S.n :]])

    def lag(z):
        return fun(z[: S.n], data, w) + y @ c(z)

    return S, z, c, lag
