"""CasADi/IPOPT baseline: the five paper mass sets, naive and strong builds.

Usage (from the repository root)::

    python -m benchmarks.casadi_biped.run_baseline [--sets 1,2,3,4,5]
        [--variants strong,naive] [--naive-budget 200] [--no-warm]

Writes ``benchmarks/results/casadi_baseline.json`` and, for the strong build,
``benchmarks/results/ipopt_solutions/set{k}.npz`` (t, q, dq, u, cot,
cot_unregularised, masses, and IPOPT's x, lam_x, lam_g for warm starts).
All solves start from :func:`gait.initial_guess` and run the continuation
:data:`gait.DEFAULT_STAGES`. No torque bounds, friction cone or knee limit.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import casadi as ca
import numpy as np

from . import gait
from . import model as bm

RESULTS = Path(__file__).resolve().parents[1] / "results"


def _record(sol):
    return {
        "status": sol.stages[-1].status if sol.stages else "not_run",
        "success": sol.success,
        "all_calls_succeeded": all(s.success for s in sol.stages),
        "stages": [
            {"name": s.name, "eps2": s.eps2, "status": s.status, "iters": s.iters, "time_s": round(s.time_s, 4),
             "objective": s.objective}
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
    constraints of FORMULATION.md in the NLP, so LICQ fails everywhere) or
    "strong_redundant_cd" (the same with IPOPT's perturb_always_cd=yes)."""
    t0 = time.perf_counter()
    if variant == "strong_redundant":
        solver = gait.GaitSolver("strong", redundant=True)
    elif variant == "strong_redundant_cd":
        solver = gait.GaitSolver("strong", redundant=True, ipopt_options={"perturb_always_cd": "yes"})
    else:
        solver = gait.GaitSolver(variant)
    out = {"setup_s": round(time.perf_counter() - t0, 2), "compile_s": round(solver.compile_s, 2), "sets": {}}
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
        print(f"[{variant}] set {k}: COT {sol.cot_reg:.4f} (unreg {sol.cot_abs:.4f}, paper {bm.PAPER_COT[k]:.4f}) "
              f"iters {sol.iters} time {sol.solve_time:.1f}s viol {sol.violation['max']:.1e} "
              f"{'ok' if sol.success else 'FAILED ' + str(rec['status'])}", flush=True)
    return out, sols, solver


def _solve_with_budget(solver, masses, budget, lift=1.0):
    """Continuation with a total wall-clock budget: each stage gets what is left."""
    x = solver.to_x(gait.initial_guess(masses, lift=lift), gait.DEFAULT_STAGES[0][1])
    lx = lg = None
    sol = gait.GaitSolution(w=x, x=x, lam_x=None, lam_g=None, masses=np.asarray(masses, float))
    left = budget
    for name, eps2, wc, wu in gait.DEFAULT_STAGES:
        if left <= 1.0:
            sol.stages.append(gait.StageResult(name, eps2, "not_run_budget_spent", False, 0, 0.0, float("nan")))
            continue
        solver.base["max_wall_time"] = float(left)
        solver._solvers.clear()
        r, st, dt = solver.solve_stage(x, masses, eps2, wc, wu, lx, lg)
        x, lx, lg = (np.array(r[a]).ravel() for a in ("x", "lam_x", "lam_g"))
        sol.stages.append(gait.StageResult(name, eps2, st["return_status"], st["return_status"] == "Solve_Succeeded",
                                           int(st["iter_count"]), dt, float(r["f"])))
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
    print(f"[warm re-solve m5*{1 + rel}] iters {sol.iters} time {sol.solve_time:.3f}s COT {sol.cot_reg:.4f} "
          f"viol {sol.violation['max']:.1e} {sol.stages[0].status}", flush=True)
    return rec


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sets", default="1,2,3,4,5")
    ap.add_argument("--variants", default="strong,naive")
    ap.add_argument("--naive-budget", type=float, default=200.0, help="wall seconds per mass set for the naive build")
    ap.add_argument("--no-warm", action="store_true", help="skip the warm re-solve")
    ap.add_argument("--out", default=str(RESULTS / "casadi_baseline.json"))
    ap.add_argument("--merge", action="store_true", help="update the variants of an existing --out file")
    ap.add_argument("--lift", type=float, default=1.0, help="swing-knee bump of gait.initial_guess (rad)")
    ap.add_argument("--no-npz", action="store_true", help="do not write the solution files")
    a = ap.parse_args(argv)
    sets = [int(s) for s in a.sets.split(",")]
    report = {
        "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "host": {"platform": platform.platform(), "cpus": os.cpu_count(), "casadi": ca.__version__},
        "problem": {"N": gait.N_DEFAULT, "T": gait.T_DEFAULT, "d": gait.D_DEFAULT, "final_eps2": 0.01,
                    "options": "no torque bounds, no friction cone, no knee limit; redundant constraints omitted "
                               "from the NLP, included in max_violation"},
        "initial_guess": f"gait.initial_guess(lift={a.lift}) (straight-leg end postures, swing-knee bump, zero torque)",
        "continuation": [list(s) for s in gait.DEFAULT_STAGES],
        "ipopt_options": gait.STRONG_IPOPT,
        "warm_ipopt_options": gait.WARM_IPOPT,
        "variants": {},
    }
    if a.merge and Path(a.out).exists():
        old = json.loads(Path(a.out).read_text())
        report["variants"] = old.get("variants", {})
        if "warm_resolve" in old:
            report["warm_resolve"] = old["warm_resolve"]
    for v in a.variants.split(","):
        budget = a.naive_budget if v == "naive" else None
        out, sols, solver = run_variant(v, sets, budget, a.lift)
        if v == "naive":
            out["budget_s_per_set"] = budget
        report["variants"][v] = out
        if v == "strong" and not a.no_npz:
            for k, s in sols.items():
                gait.save_npz(RESULTS / "ipopt_solutions" / f"set{k}.npz", s)
        if v == "strong" and 5 in sols and not a.no_warm:
            report["warm_resolve"] = warm_resolve(solver, sols[5])
        Path(a.out).parent.mkdir(parents=True, exist_ok=True)
        Path(a.out).write_text(json.dumps(report, indent=2, default=float))
    _table(report)
    return report


def _table(report):
    print(f"\n{'set':>3} {'variant':>7} {'COT':>8} {'unreg':>8} {'paper':>7} {'iters':>6} {'time s':>8} {'viol':>8}  status")
    for v, out in report["variants"].items():
        for k, r in out["sets"].items():
            print(f"{k:>3} {v:>7} {r['cot_reg']:8.4f} {r['cot_unregularised']:8.4f} {r['paper_cot']:7.4f} "
                  f"{r['iters']:6d} {r['solve_time_s']:8.2f} {r['max_violation']:8.1e}  "
                  f"{'ok' if r['success'] else r['status']}")


if __name__ == "__main__":
    main()
