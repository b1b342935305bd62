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

Time per IPOPT iteration: each strong solve is repeated (`repeat`) after the
library is compiled, and the medians of wall and process CPU time are
recorded, split into the NLP functions (CasADi's call statistics) and the
rest (IPOPT and MUMPS); one more solve of the first set runs with IPOPT's
``print_timing_statistics`` for IPOPT's own split. The C generation and gcc
times are measured once on a fresh library. `graph_reference` adds the same
timing for CasADi's whole-graph derivatives (``derivatives="graph"``).

    python -m benchmarks casadi_baseline
"""

from __future__ import annotations

import ctypes
import os
import re
import statistics
import sys
import tempfile
import time
from contextlib import contextmanager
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
    "variants": [
        "strong",
        "strong_mumps_scaling",
        "naive",
        "strong_redundant",
        "strong_redundant_cd",
    ],
    "naive_budget": 200.0,
    "warm": True,
    "lift": 1.0,
    "write_solutions": True,
    "repeat": 3,
    "graph_reference": True,
}
QUICK = {
    "sets": [5],
    "variants": ["strong"],
    "naive_budget": 60.0,
    "warm": True,
    "lift": 1.0,
    "write_solutions": False,
    "repeat": 2,
    "graph_reference": False,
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
                "cpu_s": round(s.cpu_s, 4),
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


def _timing(sol):
    """Wall and CPU time per IPOPT iteration of one solve, and the CPU split (ms)."""
    it = max(sol.iters, 1)
    cpu = sum(s.cpu_s for s in sol.stages)
    funcs = {}
    for fn in gait.NLP_FUNCTIONS:
        n = sum(s.calls[fn][0] for s in sol.stages if s.calls)
        c = sum(s.calls[fn][1] for s in sol.stages if s.calls)
        funcs[fn] = {
            "calls_per_iter": n / it,
            "cpu_ms_per_call": 1e3 * c / n if n else None,
            "cpu_ms_per_iter": 1e3 * c / it,
        }
    f_cpu = sum(v["cpu_ms_per_iter"] for v in funcs.values())
    return {
        "wall_s": sol.solve_time,
        "cpu_s": cpu,
        "ms_per_iter_wall": 1e3 * sol.solve_time / it,
        "ms_per_iter_cpu": 1e3 * cpu / it,
        "functions_cpu_ms_per_iter": f_cpu,
        "ipopt_and_mumps_cpu_ms_per_iter": 1e3 * cpu / it - f_cpu,
        "functions": funcs,
    }


def _median_timing(runs):
    """Per-key medians of `_timing` over repeated identical solves."""
    ts = [_timing(s) for s in runs]
    keys = [k for k in ts[0] if k != "functions"]
    out = {k: statistics.median(t[k] for t in ts) for k in keys}
    out["functions"] = {
        fn: {
            k: (
                statistics.median(t["functions"][fn][k] for t in ts)
                if ts[0]["functions"][fn][k] is not None
                else None
            )
            for k in ts[0]["functions"][fn]
        }
        for fn in ts[0]["functions"]
    }
    out["runs"] = len(ts)
    out["ms_per_iter_wall_each"] = [round(t["ms_per_iter_wall"], 3) for t in ts]
    out["ms_per_iter_cpu_each"] = [round(t["ms_per_iter_cpu"], 3) for t in ts]
    return out


def _strong_solver(variant, **kwargs):
    if variant == "strong_redundant":
        return gait.GaitSolver("strong", redundant=True, **kwargs)
    if variant == "strong_mumps_scaling":
        return gait.GaitSolver("strong", ipopt_options=dict(gait.MUMPS_DEFAULT_SCALING), **kwargs)
    if variant == "strong_redundant_cd":
        opts = {"perturb_always_cd": "yes", **kwargs.pop("ipopt_options", {})}
        return gait.GaitSolver("strong", redundant=True, ipopt_options=opts, **kwargs)
    return gait.GaitSolver(variant, **kwargs)


def run_variant(variant, sets, budget=None, lift=1.0, repeat=1):
    """variant: "strong", "strong_mumps_scaling" (strong with IPOPT's default MUMPS
    scaling), "naive", "strong_redundant" (strong with the two redundant
    constraints of docs/formulation.md in the NLP, so LICQ fails everywhere) or
    "strong_redundant_cd" (the same with IPOPT's perturb_always_cd=yes).
    Each set is solved `repeat` times for the timing medians."""
    t0 = time.perf_counter()
    solver = _strong_solver(variant)
    out = {
        "setup_s": round(time.perf_counter() - t0, 2),
        "compile_s": round(solver.compile_s, 2),
        "sets": {},
    }
    sols = {}
    for k in sets:
        if budget is None:
            w0 = gait.initial_guess(lift=lift)
            runs = [solver.solve(bm.PAPER_MASS_SETS[k], w0=w0) for _ in range(repeat)]
            sol = runs[0]
        else:
            sol = _solve_with_budget(solver, bm.PAPER_MASS_SETS[k], budget, lift)
            runs = [sol]
        rec = _record(sol)
        rec["paper_cot"] = bm.PAPER_COT[k]
        rec["timing"] = _median_timing(runs)
        # the repeats are the same computation: same iterations, same optimum
        rec["repeats_identical"] = all(
            r.iters == sol.iters and np.array_equal(r.w, sol.w) for r in runs
        )
        out["sets"][str(k)] = rec
        sols[k] = sol
        print(
            f"[{variant}] set {k}: COT {sol.cot_reg:.4f} (unreg {sol.cot_abs:.4f}, paper {bm.PAPER_COT[k]:.4f}) "
            f"iters {sol.iters} time {sol.solve_time:.1f}s "
            f"({rec['timing']['ms_per_iter_wall']:.2f} ms/it wall, "
            f"{rec['timing']['ms_per_iter_cpu']:.2f} CPU) viol {sol.violation['max']:.1e} "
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
                gait.StageResult(
                    name, eps2, "not_run_budget_spent", False, 0, 0.0, float("nan"), 0.0
                )
            )
            continue
        solver.base["max_wall_time"] = float(left)
        solver._solvers.clear()
        c0 = time.process_time()
        r, st, dt = solver.solve_stage(x, masses, eps2, wc, wu, lx, lg)
        cpu = time.process_time() - c0
        x, lx, lg = (np.array(r[a]).ravel() for a in ("x", "lam_x", "lam_g"))
        calls = {
            fn: (
                st.get(f"n_call_{fn}", 0),
                st.get(f"t_proc_{fn}", 0.0),
                st.get(f"t_wall_{fn}", 0.0),
            )
            for fn in gait.NLP_FUNCTIONS
        }
        sol.stages.append(
            gait.StageResult(
                name,
                eps2,
                st["return_status"],
                st["return_status"] == "Solve_Succeeded",
                int(st["iter_count"]),
                dt,
                float(r["f"]),
                cpu,
                calls,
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


@contextmanager
def _stdout_to(path):
    """Send the process's file descriptor 1 (IPOPT's C output) to `path`."""
    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    libc.fflush(None)
    saved = os.dup(1)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    os.dup2(fd, 1)
    os.close(fd)
    try:
        yield
    finally:
        libc.fflush(None)
        os.dup2(saved, 1)
        os.close(saved)


_TIMING_LINE = re.compile(r"^\s*(\w+)\.+:\s+([\d.]+) \(sys:\s+[\d.]+ wall:\s+([\d.]+)\)")


def ipopt_timing_statistics(k, lift=1.0, **solver_kwargs):
    """IPOPT's own timing split (``print_timing_statistics``) of a strong solve of set k,
    summed over the stages, in ms per iteration (CPU and wall)."""
    opts = {"print_level": 3, "print_timing_statistics": "yes", "sb": "yes"}
    solver = gait.GaitSolver("strong", ipopt_options=opts, **solver_kwargs)
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "ipopt.txt"
        with _stdout_to(log):
            sol = solver.solve(bm.PAPER_MASS_SETS[k], w0=gait.initial_guess(lift=lift))
        text = log.read_text()
    cpu, wall = {}, {}
    for line in text.splitlines():
        m = _TIMING_LINE.match(line)
        if m:
            cpu[m[1]] = cpu.get(m[1], 0.0) + float(m[2])
            wall[m[1]] = wall.get(m[1], 0.0) + float(m[3])
    it = max(sol.iters, 1)
    keep = [n for n, v in cpu.items() if v > 0 or wall[n] > 0]
    return {
        "set": k,
        "iters": sol.iters,
        "note": "one extra solve with print_level 3 and print_timing_statistics; "
        "IPOPT's names, CPU and wall ms per iteration, summed over the stages "
        "(the NLP functions are under FunctionEvaluations)",
        "cpu_ms_per_iter": {n: 1e3 * cpu[n] / it for n in keep},
        "wall_ms_per_iter": {n: 1e3 * wall[n] / it for n in keep},
    }


def compile_times(derivatives="blocks"):
    """C generation and gcc times (s) and the C size (bytes) of a fresh library."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        src = gait.generate_c(tmp, derivatives=derivatives)
        codegen = time.perf_counter() - t0
        size = src.stat().st_size
        _, total = gait.compiled_library(derivatives=derivatives, cache_dir=Path(tmp) / "lib")
    return {
        "derivatives": derivatives,
        "flags": list(gait.CFLAGS),
        "c_source_bytes": size,
        "codegen_s": round(codegen, 2),
        "codegen_and_gcc_s": round(total, 2),
        "gcc_s": round(total - codegen, 2),
    }


def graph_derivatives_reference(k, lift=1.0, repeat=1):
    """Time per iteration of set k with CasADi's whole-graph derivatives (the former build)."""
    t0 = time.perf_counter()
    solver = gait.GaitSolver("strong", derivatives="graph")
    setup = time.perf_counter() - t0
    w0 = gait.initial_guess(lift=lift)
    runs = [solver.solve(bm.PAPER_MASS_SETS[k], w0=w0) for _ in range(repeat)]
    sol = runs[0]
    print(
        f"[graph derivatives] set {k}: iters {sol.iters}, "
        f"{_timing(sol)['ms_per_iter_cpu']:.2f} ms/it CPU",
        flush=True,
    )
    return {
        "set": k,
        "setup_s": round(setup, 2),
        "compile_s": round(solver.compile_s, 2),
        "iters": sol.iters,
        "stage_iters": [s.iters for s in sol.stages],
        "cot_reg": sol.cot_reg,
        "success": sol.success,
        "timing": _median_timing(runs),
    }


def run(sets, variants, naive_budget, warm, lift, write_solutions, repeat=1, graph_reference=False):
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
        "derivatives": "blocks (gait.nlp_functions: per-block exact Jacobians and Hessians)",
        "compile": compile_times(),
        "variants": {},
    }
    print(f"[compile] {report['compile']}", flush=True)
    for v in variants:
        budget = naive_budget if v == "naive" else None
        out, sols, solver = run_variant(v, sets, budget, lift, repeat if v == "strong" else 1)
        if v == "naive":
            out["budget_s_per_set"] = budget
        report["variants"][v] = out
        if v == "strong" and write_solutions:
            for k, s in sols.items():
                gait.save_npz(SOLUTIONS / f"set{k}.npz", s)
        if v == "strong" and 5 in sols and warm:
            report["warm_resolve"] = warm_resolve(solver, sols[5])
        if v == "strong":
            report["ipopt_timing_statistics"] = ipopt_timing_statistics(sets[-1], lift)
    if graph_reference:
        report["graph_derivatives_reference"] = graph_derivatives_reference(sets[-1], lift)
    report["load_average_end"] = list(os.getloadavg())
    return report


def table(res):
    v = res["variants"]
    sets = sorted({k for out in v.values() for k in out["sets"]}, key=int)
    names = [
        n
        for n in (
            "strong",
            "strong_mumps_scaling",
            "naive",
            "strong_redundant",
            "strong_redundant_cd",
        )
        if n in v
    ]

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
    strong = v.get("strong", {}).get("sets", {})
    if strong and "timing" in next(iter(strong.values())):
        rows = []
        for k in sorted(strong, key=int):
            t = strong[k]["timing"]
            rows.append(
                (
                    k,
                    strong[k]["iters"],
                    fmt(t["ms_per_iter_wall"]),
                    fmt(t["ms_per_iter_cpu"]),
                    fmt(t["functions_cpu_ms_per_iter"]),
                    fmt(t["ipopt_and_mumps_cpu_ms_per_iter"]),
                )
            )
        g = res.get("graph_derivatives_reference")
        if g:
            t = g["timing"]
            rows.append(
                (
                    f"{g['set']}, graph derivatives",
                    g["iters"],
                    fmt(t["ms_per_iter_wall"]),
                    fmt(t["ms_per_iter_cpu"]),
                    fmt(t["functions_cpu_ms_per_iter"]),
                    fmt(t["ipopt_and_mumps_cpu_ms_per_iter"]),
                )
            )
        out += (
            "\n\nStrong build, milliseconds per IPOPT iteration (median of "
            f"{next(iter(strong.values()))['timing']['runs']} solves after compilation; "
            "CPU = process time, the NLP functions from CasADi's call statistics, the "
            "rest is IPOPT and MUMPS):\n\n"
            + md_table(
                ["set", "iterations", "wall", "CPU", "functions (CPU)", "IPOPT + MUMPS (CPU)"],
                rows,
            )
        )
        c = res.get("compile")
        if c:
            out += (
                f"\n\nLibrary: {c['c_source_bytes'] / 1e6:.2f} MB of C generated in "
                f"{fmt(c['codegen_s'])} s, gcc {' '.join(c['flags'])} {fmt(c['gcc_s'])} s."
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
