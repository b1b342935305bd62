"""The walking problem (docs/formulation.md section 2) solved by jaxbiped and by IPOPT.

For each paper mass set, in one run and from the same initial guess
(`jaxbiped.gait.default_guess`, identical to `support.casadi_biped.gait.initial_guess`)
with the same continuation stages (u^2, then COT with eps^2 = 1, 0.3, 0.1,
0.03, 0.01):

- jaxbiped: `jaxbiped.gait.optimize` (compile time reported separately; the
  solve time is the run after compilation);
- IPOPT strong: mapped SX, exact Hessian, C code generated and compiled once,
  MUMPS (`support.casadi_biped.gait.GaitSolver("strong")`);
- IPOPT naive (`naive=True`): plain MX with `casadi.solve` inside f, no code
  generation (slow; time-limited).

Also, for both, a warm re-solve of each set with the torso 0.5 kg heavier
from that solver's optimum, primal and dual: its solve time as the solver
reports it, and the wall time of the whole call (`optimize(...)` against
`GaitSolver.solve(...)`, `call_seconds_median`), which adds what each API
does around the solve.

    python -m benchmarks gait_vs_ipopt
"""

from __future__ import annotations

import statistics
import time

import numpy as np

import jaxbiped  # noqa: F401  (float64)
from jaxbiped import model
from jaxbiped.gait import default_guess, optimize
from jaxbiped.gait import transcription as tr
from jaxbiped.gait.optimize import solver_options

from .specs import baseline_spec
from .tables import fmt, md_table

NAME = "gait_vs_ipopt"
COMPARES = (
    "The walking NLP of docs/formulation.md (N = 60) for each paper mass set: "
    "`jaxbiped.gait.optimize` against IPOPT strong (mapped SX, exact Hessian, generated C, "
    "MUMPS) from the same guess and continuation: cold solve (COT, iterations, solve time "
    "after compilation, compile time) and a warm re-solve with the torso 0.5 kg heavier from "
    "each solver's own optimum, primal and dual."
)
FULL = {"sets": [1, 2, 3, 4, 5], "repeat": 5, "knots": 60, "naive": False}
QUICK = {"sets": [5], "repeat": 1, "knots": 20, "naive": False}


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


def _jaxbiped(k, repeat, knots):
    p = model.paper_params(k)
    spec = baseline_spec(knots)
    opts = solver_options(spec)
    sol = optimize(p, spec, options=opts)
    times = [sol.solve_seconds]
    for _ in range(repeat - 1):
        times.append(optimize(p, spec, options=opts).solve_seconds)
    heavier = model.from_masses(np.asarray(p.masses) + np.array([0, 0, 0, 0, 0.5]))
    warm, calls = _timed_calls(lambda: optimize(heavier, spec, init=sol, options=opts), repeat)
    return sol, {
        "status": sol.status,
        "converged": sol.converged,
        "iterations": sol.iterations,
        "warm_torso_plus_0.5kg": {
            "status": warm[0].status,
            "iterations": warm[0].iterations,
            "cot": warm[0].cot,
            "stages": [s.to_dict() for s in warm[0].stages],
            "solve_seconds_median": statistics.median(w.solve_seconds for w in warm),
            "call_seconds_median": statistics.median(calls),
        },
        "cot": sol.cot,
        "cot_unregularised": sol.cot_unregularised,
        "max_violation": sol.report.max_violation,
        "solve_seconds_median": statistics.median(times),
        "compile_seconds_first_call": sol.compile_seconds,
        "stages": [s.to_dict() for s in sol.stages],
    }


def _ipopt(solver, k, repeat, knots):
    from support.casadi_biped import gait as cg

    p = model.paper_params(k)
    w0 = np.asarray(tr.flatten(default_guess(p, baseline_spec(knots))))
    masses = np.asarray(p.masses)
    runs = [solver.solve(masses, w0=w0) for _ in range(repeat)]
    sol = runs[0]
    # the same warm re-solve as jaxbiped's: torso 0.5 kg heavier, from this
    # optimum (primal and dual), final stage only, IPOPT's warm-start options
    # and the same start barrier as jaxbiped's (1e-8)
    heavier = masses + np.array([0, 0, 0, 0, 0.5])
    warm, calls = _timed_calls(
        lambda: solver.solve(
            heavier,
            stages=cg.DEFAULT_STAGES[-1:],
            x0=sol.x,
            lam_x0=sol.lam_x,
            lam_g0=sol.lam_g,
            refine=0,
            mu_init=cg.RESOLVE_MU_INIT,
        ),
        repeat,
    )
    return sol, {
        "status": "converged" if sol.success else "failed",
        "converged": bool(sol.success),
        "warm_torso_plus_0.5kg": {
            "status": "converged" if warm[0].success else "failed",
            "iterations": int(warm[0].iters),
            "cot": float(warm[0].cot_reg),
            "solve_seconds_median": statistics.median(w.solve_time for w in warm),
            "call_seconds_median": statistics.median(calls),
        },
        "iterations": int(sol.iters),
        "cot": float(sol.cot_reg),
        "cot_unregularised": float(sol.cot_abs),
        "max_violation": float(sol.violation["max"]),
        "solve_seconds_median": statistics.median(r.solve_time for r in runs),
        "setup_seconds": float(solver.setup_s),
    }


def run(sets, repeat, knots, naive):
    from support.casadi_biped import gait as cg

    strong = cg.GaitSolver("strong", N=knots)
    slow = cg.GaitSolver("naive", N=knots, max_wall_time=120.0) if naive else None
    rows = []
    for k in sets:
        _, jrow = _jaxbiped(k, repeat, knots)
        _, irow = _ipopt(strong, k, repeat, knots)
        row = {"set": k, "paper_cot": model.PAPER_COT[k], "jaxbiped": jrow, "ipopt_strong": irow}
        if slow is not None:
            row["ipopt_naive"] = _ipopt(slow, k, 1, knots)[1]
        for r in (jrow, irow):
            r["ms_per_iteration"] = 1e3 * r["solve_seconds_median"] / max(r["iterations"], 1)
        row["cot_relative_difference"] = abs(jrow["cot"] - irow["cot"]) / irow["cot"]
        row["speed_ratio_ipopt_over_jaxbiped"] = (
            irow["solve_seconds_median"] / jrow["solve_seconds_median"]
        )
        rows.append(row)
        jw, iw = jrow["warm_torso_plus_0.5kg"], irow["warm_torso_plus_0.5kg"]
        print(
            f"set {k}: jaxbiped {jrow['status']} {jrow['iterations']} it COT {jrow['cot']:.5f} "
            f"{jrow['solve_seconds_median']:.2f} s (compile {jrow['compile_seconds_first_call']:.1f} s; "
            f"warm {jw['iterations']} it {jw['solve_seconds_median']:.3f} s) | "
            f"IPOPT {irow['status']} {irow['iterations']} it COT {irow['cot']:.5f} "
            f"{irow['solve_seconds_median']:.2f} s (warm {iw['iterations']} it "
            f"{iw['solve_seconds_median']:.3f} s)",
            flush=True,
        )
    spec = baseline_spec(knots)
    return {
        "initial_guess": "jaxbiped.gait.default_guess (lift=1, lean=0)",
        "jaxbiped_kkt": repr(solver_options(spec).kkt_solver),
        "options": spec.options_summary(),
        "sets": rows,
    }


def table(res):
    rows = []
    for r in res["sets"]:
        j, i = r["jaxbiped"], r["ipopt_strong"]
        jw, iw = j["warm_torso_plus_0.5kg"], i["warm_torso_plus_0.5kg"]
        rows.append(
            (
                r["set"],
                f"{fmt(j['cot'], 4)} / {fmt(i['cot'], 4)}",
                fmt(r["paper_cot"]),
                f"{j['iterations']} / {i['iterations']}",
                f"{fmt(j['solve_seconds_median'])} / {fmt(i['solve_seconds_median'])}",
                fmt(r["speed_ratio_ipopt_over_jaxbiped"]),
                f"{fmt(j['ms_per_iteration'])} / {fmt(i['ms_per_iteration'])}",
                f"{fmt(j['compile_seconds_first_call'])} / {fmt(i['setup_seconds'])}",
                f"{jw['iterations']} / {iw['iterations']}",
                f"{fmt(jw['solve_seconds_median'])} / {fmt(iw['solve_seconds_median'])}",
                fmt(iw["solve_seconds_median"] / jw["solve_seconds_median"]),
                f"{j['status']} / {i['status']}",
            )
        )
    return (
        "Each cell: jaxbiped / IPOPT strong. Cold: from the default guess through the "
        "continuation; warm: the torso 0.5 kg heavier, from the solver's own optimum. "
        "Ratios: IPOPT's solve time / jaxbiped's (above 1: jaxbiped is faster). ms / "
        "iteration: the cold solve's time over its iterations. Compile: jaxbiped's first call (tracing and "
        "XLA) / IPOPT's setup (CasADi's build, the generated C cached).\n\n"
        + md_table(
            [
                "set",
                "COT",
                "paper",
                "cold iterations",
                "cold solve (s)",
                "cold ratio",
                "ms / iteration",
                "compile / setup (s)",
                "warm iterations",
                "warm solve (s)",
                "warm ratio",
                "status",
            ],
            rows,
        )
    )


def headline(res):
    r = res["sets"]
    cold = statistics.median(x["speed_ratio_ipopt_over_jaxbiped"] for x in r)
    warm = statistics.median(
        x["ipopt_strong"]["warm_torso_plus_0.5kg"]["solve_seconds_median"]
        / x["jaxbiped"]["warm_torso_plus_0.5kg"]["solve_seconds_median"]
        for x in r
    )
    return (
        f"{len(r)} sets: IPOPT / jaxbiped solve time, median cold {fmt(cold)}, "
        f"warm re-solve {fmt(warm)}"
    )
