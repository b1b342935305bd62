"""The gait solve with each structured KKT strategy, beside IPOPT.

For each paper mass set at N = 60 (the baseline's problem,
`specs.baseline_spec`), from the default guess through the default
continuation, in one run:

- jaxbiped with the condensed block Cholesky and GMRES on the unreduced
  system (`StructuredKKTSolver(krylov_steps=20)`, the gait solver's default);
- the same factor with plain iterative refinement (`krylov_steps=0`), which
  stalls near feasibility on some stages (docs/solver.md);
- the unreduced block LDL^T with exact inertia and plain refinement
  (`block_ldl.BlockLDLKKTSolver`), which condenses no equality row;
- IPOPT strong (`support.casadi_biped.gait.GaitSolver("strong")`: generated C,
  MUMPS) from the same guess and stages.

Each: status, the stages that failed (a failed stage hands its point to the
next), iterations, COT, the cold solve's time after compilation (median of
`repeat`) and per iteration. Also, at set 5's default guess, the time of one
factorisation (split into the work done once per iteration, `prepare`, and
the work done for each delta_w the inertia correction tries,
`factor_prepared`) and of one refined solve, for each jaxbiped strategy,
interleaved over `repeat_pieces` rounds.

    python -m benchmarks kkt_strategies
"""

from __future__ import annotations

import importlib
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxbiped as jb
from jaxbiped.gait import transcription as tr
from jaxbiped.nlp.block_ldl import BlockLDLKKTSolver

from .specs import baseline_spec, solver_functions
from .tables import fmt, md_table

_opt = importlib.import_module("jaxbiped.gait.optimize")

NAME = "kkt_strategies"
COMPARES = (
    "The walking NLP (N = 60, the five paper sets) solved with each structured KKT "
    "strategy: the condensed block Cholesky with GMRES (default) or with plain refinement, "
    "and the unreduced block LDL^T with exact inertia; beside IPOPT strong in the same run: "
    "stages failed, iterations, COT, cold solve time; and the cost of one factorisation and "
    "one solve of each."
)
FULL = {"sets": [1, 2, 3, 4, 5], "repeat": 3, "knots": 60, "repeat_pieces": 200}
QUICK = {"sets": [5], "repeat": 1, "knots": 20, "repeat_pieces": 5}

#: strategy name -> `gait.solver_options` overrides
STRATEGIES = {
    "condensed + GMRES (default)": {},
    "condensed + refinement": {"krylov_steps": 0},
    "block LDL^T + refinement": {"kkt_solver": BlockLDLKKTSolver()},
}


def _stages_failed(stages):
    return sum(s.status != "converged" for s in stages)


def _jaxbiped(params, spec, options, repeat):
    sol = jb.optimize(params, spec, options=options)
    times = [sol.solve_seconds] + [
        jb.optimize(params, spec, options=options).solve_seconds for _ in range(repeat - 1)
    ]
    sec = statistics.median(times)
    return {
        "status": sol.status,
        "converged": sol.converged,
        "stages_failed": _stages_failed(sol.stages),
        "stages": [s.to_dict() for s in sol.stages],
        "iterations": sol.iterations,
        "cot": sol.cot,
        "max_violation": sol.report.max_violation,
        "solve_seconds_median": sec,
        "ms_per_iteration": 1e3 * sec / max(sol.iterations, 1),
        "compile_seconds_first_call": sol.compile_seconds,
    }


def _ipopt(solver, params, spec, repeat):
    w0 = np.asarray(tr.flatten(jb.default_guess(params, spec)))
    masses = np.asarray(params.masses)
    runs = [solver.solve(masses, w0=w0) for _ in range(repeat)]
    sol = runs[0]
    sec = statistics.median(r.solve_time for r in runs)
    return {
        "status": "converged" if sol.success else "failed",
        "converged": bool(sol.success),
        "iterations": int(sol.iters),
        "cot": float(sol.cot_reg),
        "max_violation": float(sol.violation["max"]),
        "solve_seconds_median": sec,
        "ms_per_iteration": 1e3 * sec / max(int(sol.iters), 1),
    }


def _pieces(spec, repeat):
    """Median ms of prepare, factor_prepared and a refined solve of each
    strategy's KKT solver, at set 5's default guess (random multipliers,
    unit sigma, delta_c as at the end of a solve, delta_w = 1e-4)."""
    params = jb.paper_params(5)
    base = _opt.solver_options(spec)
    D = base.derivatives
    S, z, c, lag = solver_functions(spec, params, jb.default_guess(params, spec))
    J = jax.jit(lambda z: D.jacobian(c, z))(z)
    H = jax.jit(lambda z: D.hessian(lag, z))(z)
    sigma = jnp.ones(S.n + S.m_in)
    dc = base.delta_c_base * 1e-9**base.kappa_c
    r_x, r_c = jnp.ones(S.n + S.m_in), jnp.ones(S.m)
    calls = {}
    for name, over in STRATEGIES.items():
        K = _opt.solver_options(spec, **over).kkt_solver
        prepare = jax.jit(lambda H, J, K=K: K.prepare(H, J, sigma, dc))
        factor = jax.jit(lambda prep, K=K: K.factor_prepared(prep, 1e-4))
        solve = jax.jit(lambda fac, K=K: K.solve(fac, r_x, r_c))
        prep = prepare(H, J)
        fac, ok = factor(prep)
        jax.block_until_ready(solve(fac))
        calls[name] = [(prepare, (H, J)), (factor, (prep,)), (solve, (fac,))]
    times = {name: [[], [], []] for name in calls}
    for _ in range(repeat):  # interleaved, so that every strategy sees the same machine
        for name, fs in calls.items():
            for i, (f, args) in enumerate(fs):
                t0 = time.perf_counter()
                jax.block_until_ready(f(*args))
                times[name][i].append(time.perf_counter() - t0)
    return {
        name: {
            k: 1e3 * statistics.median(v)
            for k, v in zip(("prepare_ms", "factor_prepared_ms", "solve_ms"), t, strict=True)
        }
        for name, t in times.items()
    }


def run(sets, repeat, knots, repeat_pieces):
    from support.casadi_biped import gait as cg

    spec = baseline_spec(knots)
    strong = cg.GaitSolver("strong", N=knots)
    options = {name: _opt.solver_options(spec, **over) for name, over in STRATEGIES.items()}
    rows = []
    for k in sets:
        params = jb.paper_params(k)
        row = {"set": k, "jaxbiped": {}}
        for name, opts in options.items():
            r = _jaxbiped(params, spec, opts, repeat)
            row["jaxbiped"][name] = r
            print(
                f"set {k} {name}: {r['status']} ({r['stages_failed']} stages failed), "
                f"{r['iterations']} it, COT {r['cot']:.5f}, {r['solve_seconds_median']:.2f} s, "
                f"{r['ms_per_iteration']:.2f} ms/it (compile {r['compile_seconds_first_call']:.1f} s)",
                flush=True,
            )
        r = _ipopt(strong, params, spec, repeat)
        row["ipopt_strong"] = r
        print(
            f"set {k} IPOPT strong: {r['status']}, {r['iterations']} it, COT {r['cot']:.5f}, "
            f"{r['solve_seconds_median']:.2f} s, {r['ms_per_iteration']:.2f} ms/it",
            flush=True,
        )
        rows.append(row)
    pieces = _pieces(spec, repeat_pieces)
    for name, p in pieces.items():
        print(
            f"{name}: prepare {p['prepare_ms']:.3f} ms, factor_prepared "
            f"{p['factor_prepared_ms']:.3f} ms, solve {p['solve_ms']:.3f} ms",
            flush=True,
        )
    return {
        "options": spec.options_summary(),
        "strategies": {name: repr(o.kkt_solver) for name, o in options.items()},
        "sets": rows,
        "pieces_at_set5_guess": pieces,
    }


def table(res):
    names = list(res["strategies"])
    rows = []
    for r in res["sets"]:
        for name in names:
            j = r["jaxbiped"][name]
            rows.append(
                (
                    r["set"],
                    name,
                    f"{j['status']} ({j['stages_failed']} failed)",
                    j["iterations"],
                    fmt(j["cot"], 4),
                    fmt(j["solve_seconds_median"]),
                    fmt(j["ms_per_iteration"]),
                )
            )
        i = r["ipopt_strong"]
        rows.append(
            (
                r["set"],
                "IPOPT strong",
                i["status"],
                i["iterations"],
                fmt(i["cot"], 4),
                fmt(i["solve_seconds_median"]),
                fmt(i["ms_per_iteration"]),
            )
        )
    out = (
        "Cold solves from the default guess through the default continuation; a failed "
        "stage hands its point to the next stage.\n\n"
        + md_table(
            [
                "set",
                "solver",
                "status (stages failed)",
                "iterations",
                "COT",
                "solve (s)",
                "ms / it",
            ],
            rows,
        )
    )
    pieces = res["pieces_at_set5_guess"]
    prow = [
        (
            name,
            fmt(p["prepare_ms"]),
            fmt(p["factor_prepared_ms"]),
            fmt(p["prepare_ms"] + p["factor_prepared_ms"]),
            fmt(p["solve_ms"]),
        )
        for name, p in pieces.items()
    ]
    return (
        out + "\n\nOne KKT factorisation and solve at set 5's default guess (ms, medians): "
        "`prepare` runs once an iteration, `factor_prepared` once for each delta_w the "
        "inertia correction tries.\n\n"
        + md_table(["strategy", "prepare", "factor_prepared", "factor", "refined solve"], prow)
    )


def headline(res):
    names = list(res["strategies"])
    parts = []
    for name in names:
        failed = sum(r["jaxbiped"][name]["stages_failed"] for r in res["sets"])
        ms = statistics.median(r["jaxbiped"][name]["ms_per_iteration"] for r in res["sets"])
        parts.append(f"{name}: {failed} stages failed, median {fmt(ms)} ms/it")
    ip = statistics.median(r["ipopt_strong"]["ms_per_iteration"] for r in res["sets"])
    return f"{len(res['sets'])} sets: " + "; ".join(parts) + f"; IPOPT strong {fmt(ip)} ms/it"
