"""`optimize`: the gait NLP solved by `jaxbiped.nlp.minimize`, with continuation.

The stages and their fallbacks are `jaxbiped.gait.continuation`'s (docs/formulation.md,
section 2). Every stage uses one compiled solve: the objective is the blend
`a * u^2 / U2_SCALE + b * COT(eps^2)` with (a, b, eps^2) traced.
The reported iteration count covers all stages.
"""

from __future__ import annotations

import dataclasses
import functools
import sys
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from .. import nlp
from ..cache import ProgramCache
from ..model import BipedParams
from . import transcription as tr
from .continuation import NO_CONTINUATION, WARM_RESOLVE, Continuation, run_continuation
from .solution import GaitSolution, StageInfo, report_from_numbers, solution_numbers
from .spec import GaitSpec, Trajectory

__all__ = [
    "NO_CONTINUATION",
    "WARM_RESOLVE",
    "Continuation",
    "build_solution",
    "constraint_function",
    "neutral_multipliers",
    "optimize",
    "problem_functions",
    "solve_stage",
    "solver_options",
    "static_key",
]


def static_key(spec: GaitSpec):
    """The spec's static fields as a hashable key (what selects a compiled program)."""
    return tuple(
        (f.name, getattr(spec, f.name))
        for f in dataclasses.fields(spec)
        if f.metadata.get("static", False)
    )


@functools.lru_cache(maxsize=64)
def problem_functions(key):
    """`(spec, fun, eq, ineq)` of the gait NLP for one `static_key`, each `f(z, data, w)`
    with `w` = (a, b, eps2) the stage weights; cached so the solver's jit cache hits."""
    spec = GaitSpec(**dict(key))

    def fun(z, data, w):
        return tr.objective(z, data, spec, w)

    def eq(z, data, w):
        return tr.equality(z, data, spec)

    def ineq(z, data, w):
        return tr.inequality(z, data, spec)

    return spec, fun, eq, ineq


@functools.lru_cache(maxsize=16)
def constraint_function(key):
    """`(z, data, w) -> (eq, ineq)`: `transcription.constraints` for one `static_key`
    (one function, so the rows share the dynamics; cached for the same reason)."""
    spec = GaitSpec(**dict(key))

    def constraints(z, data, w):
        return tr.constraints(z, data, spec)

    return constraints


def _pattern_key(spec: GaitSpec):
    """`static_key` of the problem itself: the torque scale does not change
    the sparsity pattern, so scaled and unscaled solves share one structure."""
    return static_key(dataclasses.replace(spec, torque_scale=1.0))


def _structure(key):
    """Block-tridiagonal-plus-border structure of the gait NLP (knot blocks).

    Found once per static spec from the sparsity of the derivatives at the
    default guess for paper set 5 (the pattern does not depend on the values),
    and kept for the process in `_STRUCTURES`.
    """
    if key not in _STRUCTURES:
        _STRUCTURES[key] = _find_structure(key)
    return _STRUCTURES[key]


# block structures of this process, by static spec (a dict rather than an
# lru_cache so that `optimize` can tell whether finding one is still to come)
_STRUCTURES: dict = {}


def _find_structure(key):
    from ..cache import cached_sparsity
    from ..model import paper_params
    from ..nlp.structured import BlockStructure, detect_sparsity, stacked_var_block
    from .guess import default_guess

    spec, fun, eq, ineq = problem_functions(key)
    params = paper_params(5)
    z0 = tr.flatten(default_guess(params, spec))
    data = tr.GaitData.make(params, spec)
    var_block = stacked_var_block((spec.knots + 1, 5), (spec.knots + 1, 5), (spec.n_inputs, 4))
    # the exact Hessian pattern (14 star colours at N = 60) rather than the
    # Jacobian-derived superset (39): 3x the setup time, a third of the HVPs.
    # Kept on disk beside JAX's cache, when it is on (`cached_sparsity`).
    pattern = cached_sparsity(
        f"gait {key!r}",
        lambda: detect_sparsity(
            fun, eq, ineq, z0, (data, jnp.array([0.5, 0.5, 0.1])), hessian="detect"
        ),
        n=z0.shape[0],
    )
    return BlockStructure.from_patterns(pattern, var_block)


def solver_options(
    spec: GaitSpec, *, structured: bool = True, krylov_steps: int | None = None, **overrides
) -> nlp.SolverOptions:
    """Default `SolverOptions` for the gait problem (override any field).

    `structured`: exploit the knot-by-knot sparsity (colored derivatives and a
    block-tridiagonal KKT factorisation, cost linear in N); False uses the
    dense linear algebra (cubic in N), for checking.
    `krylov_steps`: GMRES steps per restart of the structured KKT solve
    (None: the default, 20; 0: plain iterative refinement, which stalls near
    feasibility on some stages).
    """
    opts = {"max_iter": 1000}
    if structured:
        from ..nlp.structured import StructuredDerivatives, StructuredKKTSolver

        S = _structure(_pattern_key(spec))
        # The model's derivatives batch badly under vmap on CPU. Set 5, N = 60,
        # timed alone (benchmarks/iteration_cost.py): the Hessian with its 14
        # seeds one at a time 2.9 ms against 5.5 ms vmapped; the Jacobian's 26
        # seeds in two batches of 13 0.9 ms against 2.0 ms (each 0.5 s more
        # compile time); the warm re-solve 0.031 s against 0.050 s with all
        # seeds vmapped.
        # GMRES on the unreduced system, preconditioned by the condensed factor
        # (docs/solver.md, "Near-feasible stalls and the GMRES solve"): with the plain refinement
        # some stage of some paper set stalls near feasibility at every change
        # of round-off; with it every stage of sets 1-5 converges, and its
        # solve costs 2.2 ms against 1.6 ms (benchmarks/iteration_cost.py).
        opts |= {
            "derivatives": StructuredDerivatives(
                S, hvp_batch=1, jvp_batch=-(-(S.n_jac_colors + 1) // 2)
            ),
            "kkt_solver": StructuredKKTSolver(
                krylov_steps=20 if krylov_steps is None else krylov_steps, krylov_tol=1e-12
            ),
        }
    return nlp.SolverOptions(**(opts | overrides))


def _reporter(progress) -> Callable[[str], None]:
    """`optimize`'s `progress` argument as a function of one line."""
    if progress is True:
        return lambda line: print(line, file=sys.stderr, flush=True)
    if progress is False or progress is None:
        return lambda line: None
    if not callable(progress):
        raise ValueError(f"progress must be a bool or a callable, got {type(progress).__name__}")
    return progress


def _check_init(init, spec: GaitSpec) -> Trajectory:
    n = spec.knots
    want = {"q": (n + 1, 5), "dq": (n + 1, 5), "u": (spec.n_inputs, 4)}
    if isinstance(init, GaitSolution):
        init = init.trajectory
    if not isinstance(init, Trajectory):
        raise ValueError(f"init must be a Trajectory or GaitSolution, got {type(init).__name__}")
    for name, shape in want.items():
        arr = np.asarray(getattr(init, name))
        if arr.shape != shape:
            raise ValueError(f"init.{name} must have shape {shape} for this spec, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"init.{name} contains non-finite values")
    return Trajectory(
        q=jnp.asarray(init.q, float), dq=jnp.asarray(init.dq, float), u=jnp.asarray(init.u, float)
    )


def neutral_multipliers(params: BipedParams, spec: GaitSpec) -> nlp.Multipliers:
    """A start for the duals carrying no information: zero equality
    multipliers, unit inequality and bound multipliers (IPOPT's cold start).

    Starting the first stage from these, rather than with no multipliers at
    all, lets every stage of a continuation run the same compiled program."""
    lower, upper = tr.bounds(spec)
    z, data = tr.flatten(tr.zero_trajectory(spec)), tr.GaitData.make(params, spec)
    m_eq, m_in = (s.shape[0] for s in jax.eval_shape(tr.constraints, z, data, spec))
    return nlp.Multipliers(
        eq=jnp.zeros(m_eq),
        ineq=jnp.ones(m_in),
        lower=jnp.where(jnp.isfinite(lower), 1.0, 0.0),
        upper=jnp.where(jnp.isfinite(upper), 1.0, 0.0),
    )


def solve_stage(
    params: BipedParams, spec: GaitSpec, z0, weights, options, multipliers, mu_init, bound_push
):
    """Traceable core: one solve of the blended objective with `weights` = (a, b, eps2),
    started from `multipliers` with barrier `mu_init` and push `bound_push`."""
    key = static_key(spec)
    _, fun, _, _ = problem_functions(key)
    lower, upper = tr.bounds(spec)
    data = tr.GaitData.make(params, spec)
    # the rows share the dynamics: one pair function, so they are formed once
    return nlp.minimize(
        fun,
        z0,
        constraints=constraint_function(key),
        lower=lower,
        upper=upper,
        args=(data, weights),
        options=options,
        init_multipliers=multipliers,
        mu_init=mu_init,
        bound_push=bound_push,
        x_scale=_x_scale(spec),
    )


def _x_scale(spec: GaitSpec):
    """`spec.torque_scale` on the torques, 1 elsewhere; None when unscaled
    (the default program stays as it was)."""
    if spec.torque_scale == 1.0:
        return None
    zero = tr.zero_trajectory(spec)
    return tr.flatten(
        Trajectory(
            q=jnp.ones_like(zero.q),
            dq=jnp.ones_like(zero.dq),
            u=jnp.full_like(zero.u, spec.torque_scale),
        )
    )


_solve_stage_jit = jax.jit(solve_stage, static_argnames=("options",))
# compiled stage solves of this process, by (static spec, options, params tree)
_COMPILED = ProgramCache(maxsize=8)


def optimize(
    params: BipedParams,
    spec: GaitSpec = GaitSpec(),
    init: Trajectory | GaitSolution | None = None,
    *,
    continuation: Continuation | None = None,
    options: nlp.SolverOptions | None = None,
    verbose: bool = False,
    progress: bool | Callable[[str], None] = False,
    stability=None,
) -> GaitSolution:
    """Optimize one periodic walking step.

    Args:
        params: the biped (`BipedParams`).
        spec: the problem (`GaitSpec`).
        init: initial guess (a `Trajectory`, or a `GaitSolution` to warm-start from,
            multipliers included); default `default_guess(params, spec)`.
        continuation: stage schedule; default `Continuation()` from a cold guess and
            a single stage when warm-starting from a `GaitSolution`.
        options: `SolverOptions` (its `mu_init` / `bound_push` start a cold first
            stage; warm-started stages use `continuation.warm_mu` and
            `options.warm_start_bound_push`).
        verbose: print the solver's iteration table.
        progress: report the work as it goes, one line before each one-off
            preparation (finding the sparsity pattern, compiling the stage solve:
            tens of seconds on a small CPU the first time), one after it with its
            duration, and one after each stage with its status, iterations,
            objective and time. True prints the lines on stderr; a callable is
            called with each line (a `str`, no newline); False (default): silent.
        stability: a `jaxbiped.Stability` (lambda_max, wn): minimise COT subject
            to the closed loop's lambda <= lambda_max as well, starting from this
            call's COT optimum (`jaxbiped.optimize_stable`).

    Returns:
        a `GaitSolution` (check `.converged` / `.status`); with `stability`, a
        `jaxbiped.StableGait` (its `.solution` the gait).

    Raises:
        ValueError: for a malformed `init` or `params`.
    """
    from .guess import default_guess

    if not isinstance(params, BipedParams):
        raise ValueError(f"params must be a BipedParams, got {type(params).__name__}")
    if not isinstance(spec, GaitSpec):
        raise ValueError(f"spec must be a GaitSpec, got {type(spec).__name__}")
    if stability is not None:
        from ..codesign.stable_gait import Stability, optimize_stable

        if not isinstance(stability, Stability):
            raise ValueError(f"stability must be a Stability, got {type(stability).__name__}")
        start = optimize(
            params,
            spec,
            init,
            continuation=continuation,
            options=options,
            verbose=verbose,
            progress=progress,
        )
        return optimize_stable(params, spec, stability, start, progress=progress)
    multipliers = None
    if isinstance(init, GaitSolution):
        multipliers = init.result.multipliers
        if continuation is None:
            continuation = WARM_RESOLVE
    say = _reporter(progress)
    traj0 = default_guess(params, spec) if init is None else _check_init(init, spec)
    continuation = Continuation() if continuation is None else continuation
    if options is None:
        finding = _pattern_key(spec) not in _STRUCTURES
        if finding:
            say(
                "finding the sparsity pattern (read from disk when an earlier run "
                "kept it: see jaxbiped.cache)"
            )
        t0 = time.perf_counter()
        options = solver_options(spec)
        if finding:
            say(f"sparsity pattern ready in {time.perf_counter() - t0:.1f} s")
    options = dataclasses.replace(options, verbose=verbose or options.verbose)
    stages = continuation.stages(spec)

    z0 = tr.flatten(traj0)
    # Every stage runs one compiled program: weights, start multipliers,
    # barrier and bound push are traced (unrolling the stages into one
    # program, or compiling cold and warm starts apart, multiplies compile time).
    compile_seconds = 0.0
    compiled = None

    def program(z, w, mult, mu, push):
        nonlocal compiled, compile_seconds
        if compiled is None:
            key = (static_key(spec), options, jax.tree_util.tree_structure(params))
            compiled = _COMPILED.get(key)
            if compiled is None:
                say(
                    f"compiling the stage solve, N={spec.knots} (or loading it from JAX's "
                    "compilation cache, when that is on and holds it)"
                )
                t0 = time.perf_counter()
                compiled = _solve_stage_jit.lower(
                    params, spec, z, w, options, mult, mu, push
                ).compile()
                compile_seconds += time.perf_counter() - t0
                _COMPILED.put(key, compiled)
                say(f"compiled in {compile_seconds:.1f} s")
        return functools.partial(compiled, params, spec)

    def report(run):
        a, _, e2 = run.weights
        res = run.result
        rerun = f", fallback run from barrier {run.warm_mu:g}" if run.attempt else ""
        say(
            f"stage {run.stage + 1}/{len(stages)} ({'u2' if a > 0 else 'cot'}, eps2={e2:g}"
            f"{rerun}): {nlp.status_name(res.status)}, {int(res.iterations)} iterations, "
            f"objective {float(res.fun):.6g}, {run.seconds:.2f} s"
        )

    # (a warm start never needs them: 12 ms, a third of a warm re-solve)
    cold = multipliers is None
    run = run_continuation(
        program,
        z0,
        neutral_multipliers(params, spec) if cold else multipliers,
        stages,
        continuation.attempts(options),
        cold=cold,
        cold_start=(options.mu_init, options.bound_push),
        on_stage=report,
    )
    return build_solution(
        params,
        spec,
        [r.result for r in run.stages],
        [r.weights for r in run.stages],
        wall_seconds=run.wall_seconds,
        compile_seconds=compile_seconds,
    )


def build_solution(
    params, spec, results, stages, wall_seconds=float("nan"), compile_seconds=float("nan")
) -> GaitSolution:
    """Assemble a `GaitSolution` from the stage results (concrete values)."""
    final = results[-1]
    nums = solution_numbers(final.x, tr.GaitData.make(params, spec), spec)
    info = tuple(
        StageInfo(
            cost="u2" if a > 0 else "cot",
            eps2=e2,
            status=nlp.status_name(r.status),
            iterations=int(r.iterations),
            objective=float(r.fun),
            history=None if r.history is None else r.history.to_dict(),
        )
        for (a, _, e2), r in zip(stages, results, strict=True)
    )
    return GaitSolution(
        params=params,
        spec=spec,
        t=np.asarray(nums["t"]),
        q=np.asarray(nums["q"]),
        dq=np.asarray(nums["dq"]),
        u=np.asarray(nums["u"]),
        cot=float(nums["cot"]),
        cot_unregularised=float(nums["cot_unregularised"]),
        result=final,
        iterations=int(sum(s.iterations for s in info)),
        stages=info,
        report=report_from_numbers(nums, spec),
        solve_seconds=wall_seconds,
        compile_seconds=compile_seconds,
    )
