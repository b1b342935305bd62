"""The paper's Table II (five mass sets) with jaxbiped's own solver under a
friction cone |F_x| <= mu F_y (mu = 0.25), beside the paper's COT_opt.

`jaxbiped reproduce` solves Table II without friction; this study adds the
cone. Every set starts from `default_guess` with the default continuation
(u^2, then COT with eps^2 = 1 ... 0.01).

    python -m benchmarks table2_friction
"""

from __future__ import annotations

import time

import jaxbiped  # noqa: F401  (float64)
from jaxbiped import model
from jaxbiped.gait import GaitSpec, optimize
from jaxbiped.gait.optimize import solver_options

NAME = "table2_friction"
COMPARES = (
    "Table II (optimal COT of the five paper mass sets) solved by jaxbiped with a friction "
    "cone, mu = 0.25, beside the paper's COT_opt: status, iterations, COT, the largest "
    "torque."
)
FULL = {"sets": [1, 2, 3, 4, 5], "knots": 60, "friction": 0.25}
QUICK = {"sets": [5], "knots": 20, "friction": 0.25}

HEADER = "| set | status | iterations | COT | COT (unreg.) | paper | ratio | max abs torque (N m) |"


def run(sets, knots, friction):
    exempt = 5 if knots >= 60 else max(1, round(5 * knots / 60))
    spec = GaitSpec(knots=knots, exempt=exempt, friction=friction)
    opts = solver_options(spec)
    rows = []
    for s in sets:
        t0 = time.perf_counter()
        sol = optimize(model.paper_params(s), spec, options=opts)
        paper = float(model.PAPER_COT[s])
        rows.append(
            {
                "set": s,
                "status": sol.status,
                "converged": sol.converged,
                "iterations": sol.iterations,
                "cot": sol.cot,
                "cot_unregularised": sol.cot_unregularised,
                "paper_cot": paper,
                "ratio": sol.cot / paper,
                "max_violation": sol.report.max_violation,
                "max_abs_torque_Nm": float(abs(sol.u).max()),
                "solve_seconds": sol.solve_seconds,
                "wall_seconds_incl_compile": time.perf_counter() - t0,
            }
        )
        print(f"set {s}: {sol.message()}", flush=True)
    return {"spec": spec.options_summary(), "kkt_solver": repr(opts.kkt_solver), "rows": rows}


def table(res):
    lines = [HEADER, "|---|---|---|---|---|---|---|---|"]
    for r in res["rows"]:
        lines.append(
            f"| {r['set']} | {r['status']} | {r['iterations']} | {r['cot']:.4f} | "
            f"{r['cot_unregularised']:.4f} | {r['paper_cot']:.4f} | {r['ratio']:.2f} | "
            f"{r['max_abs_torque_Nm']:.0f} |"
        )
    spec = res["spec"]
    extra = f" (GMRES steps {res['krylov_steps']})" if "krylov_steps" in res else ""
    return (
        f"Friction coefficient {spec.get('friction')}, N = {spec.get('knots')}{extra}.\n\n"
        + "\n".join(lines)
    )


def headline(res):
    ok = sum(r["converged"] for r in res["rows"])
    lo, hi = min(r["ratio"] for r in res["rows"]), max(r["ratio"] for r in res["rows"])
    return (
        f"with friction 0.25: {ok}/{len(res['rows'])} sets converged, COT / paper {lo:.2f}-{hi:.2f}"
    )
