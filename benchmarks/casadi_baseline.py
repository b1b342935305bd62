"""The CasADi/IPOPT baseline alone: the five paper mass sets, naive and strong builds.

The reference the gait benchmarks compare with (`support/casadi_biped`).
All solves start from `gait.initial_guess` and run the continuation
`gait.DEFAULT_STAGES`. No torque bounds, friction cone or knee limit. The
strong build's optima, primal and dual, are written to
``benchmarks/results/ipopt_solutions/set{k}.npz`` (t, q, dq, u, cot,
cot_unregularised, masses, and IPOPT's x, lam_x, lam_g) in the full run.
`strong_redundant` adds the two redundant constraints of docs/formulation.md to
the NLP (LICQ fails), `strong_redundant_cd` the same with IPOPT's
``perturb_always_cd=yes``.

    python -m benchmarks casadi_baseline
"""

from __future__ import annotations

import time
from pathlib import Path

import casadi as ca
import numpy as np

from support.casadi_biped import gait
from support.casadi_biped import model as bm

from .tables import fmt, md_table

NAME = "casadi_baseline"
COMPARES = (
    "The IPOPT baseline alone (`support/casadi_biped`): the strong build (mapped SX, "
    "exact Hessian, generated C, MUMPS) against the naive one (plain MX, CasADi's virtual "
    "machine) on the five paper mass sets, from the same guess and continuation, beside "
    "the paper's COT."
)
FULL = {
    "sets": [1, 2, 3, 4, 5],
    "variants": ["strong", "naive", "strong_redundant", "strong_redundant_cd"],
    "naive_budget": 200.0,
    "warm": True,
    "lift": 1.0,
    "write_solutions": True,
}
QUICK = {
    "sets": [5],
    "variants": ["strong"],
    "naive_budget": 60.0,
    "warm": True,
    "lift": 1.0,
    "write_solutions": False,
}
SOLUTIONS = Path(__file__).resolve().parent / "results" / "ipopt_solutions"


def _record(sol):
    return {
        "status": sol.stages[-1].status if sol.stages else "not_run",
        "success": sol.success,
        "all_calls_succeeded": all(s.success for s in sol.stages),
        "stages": [
            {
                "name": s.name,
                "eps2": s.eps2,
                "status": s.status,
                "iters": s.iters,
                "time_s": round(s.time_s, 4),
                "objective": s.objective,
            }
            for s in sol.stages
        ],
        "iters": sol.iters,
        "solve_time_s": round(sol.solve_time, 3),
        "cot_reg": sol.cot_reg,
        "cot_unregularised": sol.cot_abs,
        "max_violation": sol.violation["max"],
        "violation": sol.violation,
        "max_abs_torque": float(np.abs(gait.unpack(sol.w)[2]).max()),
    }


def run_variant(variant, sets, budget=None, lift=1.0):
    """variant: "strong", "naive", "strong_redundant" (strong with the two redundant
    constraints of docs/formulation.md in the NLP, so LICQ fails everywhere) or
    "strong_redundant_cd" (the same with IPOPT's perturb_always_cd=yes)."""
    t0 = time.perf_counter()
    if variant == "strong_redundant":
        solver = gait.GaitSolver("strong", redundant=True)
    elif variant == "strong_redundant_cd":
        solver = gait.GaitSolver(
            "strong", redundant=True, ipopt_options={"perturb_always_cd": "yes"}
        )
    else:
        solver = gait.GaitSolver(variant)
    out = {
        "setup_s": round(time.perf_counter() - t0, 2),
        "compile_s": round(solver.compile_s, 2),
        "sets": {},
    }
    sols = {}
    for k in sets:
        if budget is None:
            sol = solver.solve(bm.PAPER_MASS_SETS[k], w0=gait.initial_guess(lift=lift))
        else:
            sol = _solve_with_budget(solver, bm.PAPER_MASS_SETS[k], budget, lift)
        rec = _record(sol)
        rec["paper_cot"] = bm.PAPER_COT[k]
        out["sets"][str(k)] = rec
        sols[k] = sol
        print(
            f"[{variant}] set {k}: COT {sol.cot_reg:.4f} (unreg {sol.cot_abs:.4f}, paper {bm.PAPER_COT[k]:.4f}) "
            f"iters {sol.iters} time {sol.solve_time:.1f}s viol {sol.violation['max']:.1e} "
            f"{'ok' if sol.success else 'FAILED ' + str(rec['status'])}",
            flush=True,
        )
    return out, sols, solver


def _solve_with_budget(solver, masses, budget, lift=1.0):
    """Continuation with a total wall-clock budget: each stage gets what is left."""
    x = solver.to_x(gait.initial_guess(masses, lift=lift), gait.DEFAULT_STAGES[0][1])
    lx = lg = None
    sol = gait.GaitSolution(w=x, x=x, lam_x=None, lam_g=None, masses=np.asarray(masses, float))
    left = budget
    for name, eps2, wc, wu in gait.DEFAULT_STAGES:
        if left <= 1.0:
            sol.stages.append(
                gait.StageResult(name, eps2, "not_run_budget_spent", False, 0, 0.0, float("nan"))
            )
            continue
        solver.base["max_wall_time"] = float(left)
        solver._solvers.clear()
        r, st, dt = solver.solve_stage(x, masses, eps2, wc, wu, lx, lg)
        x, lx, lg = (np.array(r[a]).ravel() for a in ("x", "lam_x", "lam_g"))
        sol.stages.append(
            gait.StageResult(
                name,
                eps2,
                st["return_status"],
                st["return_status"] == "Solve_Succeeded",
                int(st["iter_count"]),
                dt,
                float(r["f"]),
            )
        )
        left -= dt
    sol.x, sol.lam_x, sol.lam_g, sol.w = x, lx, lg, x[: gait.n_vars()]
    sol.cot_reg, sol.cot_abs, _ = gait.cot_values(sol.w, masses)
    sol.violation = gait.max_violation(sol.w, masses)
    return sol


def warm_resolve(solver, sol5, rel=0.01):
    """Re-solve from the set-5 optimum (primal + dual) with the torso mass perturbed by `rel`."""
    m = bm.PAPER_MASS_SETS[5].copy()
    m[4] *= 1.0 + rel
    stage = (gait.DEFAULT_STAGES[-1],)
    sol = solver.solve(m, stages=stage, x0=sol5.x, lam_x0=sol5.lam_x, lam_g0=sol5.lam_g)
    rec = _record(sol)
    rec["masses"] = m.tolist()
    rec["from"] = "set 5 optimum, primal and dual, warm_start_init_point=yes"
    print(
        f"[warm re-solve m5*{1 + rel}] iters {sol.iters} time {sol.solve_time:.3f}s COT {sol.cot_reg:.4f} "
        f"viol {sol.violation['max']:.1e} {sol.stages[0].status}",
        flush=True,
    )
    return rec


def run(sets, variants, naive_budget, warm, lift, write_solutions):
    report = {
        "problem": {
            "N": gait.N_DEFAULT,
            "T": gait.T_DEFAULT,
            "d": gait.D_DEFAULT,
            "final_eps2": 0.01,
            "options": "no torque bounds, no friction cone, no knee limit; redundant constraints omitted "
            "from the NLP, included in max_violation",
        },
        "initial_guess": f"gait.initial_guess(lift={lift}) (straight-leg end postures, swing-knee bump, zero torque)",
        "continuation": [list(s) for s in gait.DEFAULT_STAGES],
        "ipopt_options": gait.STRONG_IPOPT,
        "warm_ipopt_options": gait.WARM_IPOPT,
        "casadi": ca.__version__,
        "variants": {},
    }
    for v in variants:
        budget = naive_budget if v == "naive" else None
        out, sols, solver = run_variant(v, sets, budget, lift)
        if v == "naive":
            out["budget_s_per_set"] = budget
        report["variants"][v] = out
        if v == "strong" and write_solutions:
            for k, s in sols.items():
                gait.save_npz(SOLUTIONS / f"set{k}.npz", s)
        if v == "strong" and 5 in sols and warm:
            report["warm_resolve"] = warm_resolve(solver, sols[5])
    return report


def table(res):
    v = res["variants"]
    sets = sorted({k for out in v.values() for k in out["sets"]}, key=int)
    names = [n for n in ("strong", "naive", "strong_redundant", "strong_redundant_cd") if n in v]

    def cell(name, k):
        r = v[name]["sets"].get(k)
        if r is None:
            return "-"
        cot = fmt(r["cot_reg"])
        return (
            f"{cot}, {r['iters']} it, {fmt(r['solve_time_s'])} s"
            if r["success"]
            else f"({cot}, {r['status']}), {r['iters']} it, {fmt(r['solve_time_s'])} s"
        )

    paper = {
        k: next(out["sets"][k]["paper_cot"] for out in v.values() if k in out["sets"]) for k in sets
    }
    rows = [(k, *(cell(n, k) for n in names), fmt(paper[k])) for k in sets]
    out = (
        "COT (regularised, eps^2 = 0.01), IPOPT iterations and IPOPT wall time summed over the "
        "continuation (setup apart); in parentheses: not `Solve_Succeeded`.\n\n"
        + md_table(["set", *names, "paper"], rows)
    )
    w = res.get("warm_resolve")
    if w:
        out += (
            f"\n\nWarm re-solve from the set-5 optimum, primal and dual, torso mass "
            f"{fmt(w['masses'][4])} kg: {w['iters']} iterations, {fmt(w['solve_time_s'])} s, "
            f"COT {fmt(w['cot_reg'], 4)} ({w['status']})."
        )
    return out


def headline(res):
    s = res["variants"]["strong"]["sets"]
    ok = sum(r["success"] for r in s.values())
    return (
        f"strong build: {ok}/{len(s)} sets solved, "
        f"{min(r['iters'] for r in s.values())}-{max(r['iters'] for r in s.values())} iterations"
    )
