"""COT*(masses): the optimal cost of transport as a differentiable function.

The optimum is re-solved from a nearby `GaitSolution` (one warm-started
stage at the spec's own cost) and differentiated through the NLP solver's
implicit layer: the active-set KKT sensitivities at the optimum, not an
unrolled iteration. Valid where the active set does not change near
`masses` (strict complementarity); check the returned result's `converged`.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from .. import nlp
from ..gait import transcription as tr
from ..gait.continuation import Continuation
from ..gait.optimize import (
    constraint_function,
    problem_functions,
    solve_stage,
    solver_options,
    static_key,
)
from ..gait.solution import GaitSolution
from ..model import from_masses


@functools.partial(jax.jit, static_argnames=("spec", "options", "warm_mu"))
def warm_solve(masses, z0, mult, *, spec, options, warm_mu):
    """One warm-started stage at the spec's own cost for link masses `masses (5,)` kg,
    from `z0` and `mult`; returns `(objective, nlp.Result)` (differentiable in
    `masses` through the solver's implicit layer)."""
    a, b = (1.0, 0.0) if spec.cost == "u2" else (0.0, 1.0)
    w = jnp.array([a, b, spec.eps2], dtype=float)
    res = solve_stage(
        from_masses(masses),
        spec,
        z0,
        w,
        options,
        mult,
        jnp.asarray(warm_mu, float),
        jnp.asarray(options.warm_start_bound_push, float),
    )
    return res.fun, res


def optimal_cot(
    masses,
    warm: GaitSolution,
    *,
    options: nlp.SolverOptions | None = None,
    warm_mu: float = Continuation().warm_mu,
):
    """Optimal objective (regularised COT for the default spec) at link masses
    `masses (5,)` kg, re-solved from `warm`; differentiable in `masses`
    (`jax.grad`, `jax.jacfwd`) by implicit differentiation.

    Returns:
        `(value, result)`: use `jax.value_and_grad(optimal_cot,
        has_aux=True)`; `result` is the `nlp.Result` of the re-solve.
    """
    if not isinstance(warm, GaitSolution):
        raise ValueError(f"warm must be a GaitSolution, got {type(warm).__name__}")
    if jnp.shape(masses) != (5,):
        raise ValueError(f"masses must have shape (5,), got {jnp.shape(masses)}")
    spec = warm.spec
    options = solver_options(spec) if options is None else options
    z0 = tr.flatten(warm.trajectory)
    return warm_solve(
        jnp.asarray(masses, float),
        z0,
        warm.result.multipliers,
        spec=spec,
        options=options,
        warm_mu=float(warm_mu),
    )


@functools.partial(jax.jit, static_argnames=("spec",))
def _lagrangian_grad(masses, z, mult, *, spec):
    key = static_key(spec)
    _, fun, _, _ = problem_functions(key)
    pair = constraint_function(key)
    a, b = (1.0, 0.0) if spec.cost == "u2" else (0.0, 1.0)
    w = jnp.array([a, b, spec.eps2], dtype=float)

    def lagrangian(m):
        data = tr.GaitData.make(from_masses(m), spec)
        # stationarity convention of nlp.Multipliers: grad f + J_eq^T eq - J_in^T ineq = 0
        eq, ineq = pair(z, data, w)
        return fun(z, data, w) + jnp.dot(mult.eq, eq) - jnp.dot(mult.ineq, ineq)

    return jax.grad(lagrangian)(masses)


def optimal_cot_gradient(solution: GaitSolution):
    """dCOT*/dm (5,) per kg at a converged optimum, by the envelope theorem.

    At a KKT point the derivative of the optimal value with respect to a
    parameter is the partial derivative of the Lagrangian,
    dV/dm = d_m [f + eq . c_eq - ineq . c_in](z*, multipliers*; m): the KKT
    multipliers are the optimum's sensitivities, and no linear system is
    solved (the same first-order result as `optimal_cot` under `jax.grad`,
    which also solves the KKT system for dz*/dm). Bounds do not depend on m.
    Valid where the active set does not change; accurate to the solver's
    tolerance.
    """
    if not isinstance(solution, GaitSolution):
        raise ValueError(f"solution must be a GaitSolution, got {type(solution).__name__}")
    return _lagrangian_grad(
        jnp.asarray(solution.params.masses, float),
        tr.flatten(solution.trajectory),
        solution.result.multipliers,
        spec=solution.spec,
    )
