"""The walking problem (FORMULATION.md section 2) solved by jaxbiped and by IPOPT.

For each paper mass set, in one run and from the same initial guess
(`jaxbiped.gait.default_guess`, identical to `casadi_biped.gait.initial_guess`)
with the same continuation stages (u^2, then COT with eps^2 = 1, 0.3, 0.1,
0.03, 0.01):

- jaxbiped: `jaxbiped.gait.optimize` (compile time reported separately; the
  solve time is the run after compilation);
- IPOPT strong: mapped SX, exact Hessian, C code generated and compiled once,
  MUMPS (`casadi_biped.gait.GaitSolver("strong")`);
- IPOPT naive: plain MX with `casadi.solve` inside f, no code generation
  (`--naive`, slow; time-limited).

Also, for both, a warm re-solve of each set with the torso 0.5 kg heavier
from that solver's optimum, primal and dual: its solve time as the solver
reports it, and the wall time of the whole call (`optimize(...)` against
`GaitSolver.solve(...)`, `call_seconds_median`), which adds what each API
does around the solve. Writes JSON and prints a line per set.

`--torque-scale S` gives jaxbiped `GaitSpec(torque_scale=S)` (its solver
works in u / S; the problem is the same, IPOPT's run is unchanged).

    python benchmarks/gait_vs_ipopt.py [--sets 1 2 3 4 5] [--naive] [--repeat 3] [--krylov K]
                                       [--torque-scale S]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jaxbiped  # noqa: E402,F401
from jaxbiped import model  # noqa: E402
from jaxbiped.gait import GaitSpec, default_guess, optimize  # noqa: E402
from jaxbiped.gait.optimize import solver_options  # noqa: E402
from jaxbiped.gait import transcription as tr  # noqa: E402
from jaxbiped.io import atomic_write_bytes, machine_info, package_versions  # noqa: E402


def _timed_calls(call, repeat):
    """`repeat` results of `call()` and the wall time of each whole call (s):
    the solver's own time plus whatever its API adds around it (argument
    checks, building the result), which is what a loop of re-solves pays."""
    out, seconds = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out.append(call())
        seconds.append(time.perf_counter() - t0)
    return out, seconds


def _jaxbiped(k, repeat, krylov=None, torque_scale=1.0):
    p = model.paper_params(k)
    spec = GaitSpec(torque_scale=torque_scale)
    opts = solver_options(spec, krylov_steps=krylov)
    sol = optimize(p, spec, options=opts)
    times = [sol.solve_seconds]
    for _ in range(repeat - 1):
        times.append(optimize(p, spec, options=opts).solve_seconds)
    heavier = model.from_masses(np.asarray(p.masses) + np.array([0, 0, 0, 0, 0.5]))
    warm, calls = _timed_calls(lambda: optimize(heavier, spec, init=sol, options=opts), repeat)
    return sol, {"status": sol.status, "converged": sol.converged, "iterations": sol.iterations,
                 "warm_torso_plus_0.5kg": {
                     "status": warm[0].status, "iterations": warm[0].iterations,
                     "cot": warm[0].cot, "stages": [s.__dict__ for s in warm[0].stages],
                     "solve_seconds_median": statistics.median(w.solve_seconds for w in warm),
                     "call_seconds_median": statistics.median(calls)},
                 "cot": sol.cot, "cot_unregularised": sol.cot_unregularised,
                 "max_violation": sol.report.max_violation,
                 "solve_seconds_median": statistics.median(times),
                 "compile_seconds_first_call": sol.compile_seconds,
                 "stages": [s.__dict__ for s in sol.stages]}


def _ipopt(solver, k, repeat):
    from casadi_biped import gait as cg

    p = model.paper_params(k)
    w0 = np.asarray(tr.flatten(default_guess(p, GaitSpec())))
    masses = np.asarray(p.masses)
    runs = [solver.solve(masses, w0=w0) for _ in range(repeat)]
    sol = runs[0]
    # the same warm re-solve as jaxbiped's: torso 0.5 kg heavier, from this
    # optimum (primal and dual), final stage only, IPOPT's warm-start options
    # and the same start barrier as jaxbiped's (1e-8)
    heavier = masses + np.array([0, 0, 0, 0, 0.5])
    warm, calls = _timed_calls(
        lambda: solver.solve(heavier, stages=cg.DEFAULT_STAGES[-1:], x0=sol.x, lam_x0=sol.lam_x,
                             lam_g0=sol.lam_g, refine=0, mu_init=cg.RESOLVE_MU_INIT), repeat)
    return sol, {"status": "converged" if sol.success else "failed", "converged": bool(sol.success),
                 "warm_torso_plus_0.5kg": {
                     "status": "converged" if warm[0].success else "failed",
                     "iterations": int(warm[0].iters), "cot": float(warm[0].cot_reg),
                     "solve_seconds_median": statistics.median(w.solve_time for w in warm),
                     "call_seconds_median": statistics.median(calls)},
                 "iterations": int(sol.iters), "cot": float(sol.cot_reg),
                 "cot_unregularised": float(sol.cot_abs), "max_violation": float(sol.violation["max"]),
                 "solve_seconds_median": statistics.median(r.solve_time for r in runs),
                 "setup_seconds": float(solver.setup_s)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sets", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--naive", action="store_true", help="also run the naive IPOPT build")
    ap.add_argument("--krylov", type=int, default=None, metavar="K",
                    help="GMRES steps of jaxbiped's KKT solve (default: the gait solver's, 20; "
                         "0: plain iterative refinement)")
    ap.add_argument("--torque-scale", type=float, default=1.0, metavar="S",
                    help="jaxbiped's GaitSpec.torque_scale (default 1: unscaled)")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/gait_vs_ipopt.json"))
    args = ap.parse_args(argv)
    if not args.torque_scale > 0:
        raise SystemExit("--torque-scale must be > 0")
    from casadi_biped import gait as cg

    strong = cg.GaitSolver("strong")
    naive = cg.GaitSolver("naive", max_wall_time=120.0) if args.naive else None
    rows = []
    for k in args.sets:
        jsol, jrow = _jaxbiped(k, args.repeat, args.krylov, args.torque_scale)
        isol, irow = _ipopt(strong, k, args.repeat)
        row = {"set": k, "paper_cot": model.PAPER_COT[k], "jaxbiped": jrow, "ipopt_strong": irow}
        if naive is not None:
            row["ipopt_naive"] = _ipopt(naive, k, 1)[1]
        row["cot_relative_difference"] = abs(jrow["cot"] - irow["cot"]) / irow["cot"]
        row["speed_ratio_ipopt_over_jaxbiped"] = irow["solve_seconds_median"] / jrow["solve_seconds_median"]
        rows.append(row)
        jw, iw = jrow["warm_torso_plus_0.5kg"], irow["warm_torso_plus_0.5kg"]
        print(f"set {k}: jaxbiped {jrow['status']} {jrow['iterations']} it COT {jrow['cot']:.5f} "
              f"{jrow['solve_seconds_median']:.2f} s (compile {jrow['compile_seconds_first_call']:.1f} s; "
              f"warm {jw['iterations']} it {jw['solve_seconds_median']:.3f} s, "
              f"call {jw['call_seconds_median']:.3f} s) | "
              f"IPOPT {irow['status']} {irow['iterations']} it COT {irow['cot']:.5f} "
              f"{irow['solve_seconds_median']:.2f} s (warm {iw['iterations']} it "
              f"{iw['solve_seconds_median']:.3f} s, call {iw['call_seconds_median']:.3f} s) "
              f"| paper {model.PAPER_COT[k]}", flush=True)

    res = {"benchmark": "gait_vs_ipopt", "date": time.strftime("%Y-%m-%d"),
           "machine": machine_info(),
           "versions": package_versions(),
           "initial_guess": "jaxbiped.gait.default_guess (lift=1, lean=0)",
           "jaxbiped_kkt": repr(solver_options(GaitSpec(), krylov_steps=args.krylov).kkt_solver),
           "options": GaitSpec(torque_scale=args.torque_scale).options_summary(), "sets": rows}
    atomic_write_bytes(args.out, (json.dumps(res, indent=2, default=float) + "\n").encode())
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
