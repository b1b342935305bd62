"""The paper's Table II (five mass sets) with jaxbiped's own solver, with
optional extra constraints, written as JSON and printed as Markdown.

    python scripts/table2.py [--knots 60] [--friction 0.25] [--torque-bound B]
                             [--knee-limit] [--krylov K] [--out benchmarks/results/table2.json]

Every set starts from `default_guess` with the default continuation (u^2,
then COT with eps^2 = 1 ... 0.01); the paper's COT_opt is printed beside ours.
"""

from __future__ import annotations

import argparse
import time

import jaxbiped  # noqa: F401  (float64)
from jaxbiped import model
from jaxbiped.gait import GaitSpec, optimize
from jaxbiped.gait.optimize import solver_options
from jaxbiped.io import atomic_write_json, package_versions


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--knots", type=int, default=60)
    ap.add_argument("--friction", type=float, default=None)
    ap.add_argument("--torque-bound", type=float, default=None)
    ap.add_argument("--knee-limit", action="store_true")
    ap.add_argument("--krylov", type=int, default=None, metavar="K",
                    help="GMRES steps of the KKT solve (default: the gait solver's, 20; "
                         "0: plain iterative refinement)")
    ap.add_argument("--sets", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    ap.add_argument("--out", default="benchmarks/results/table2.json")
    a = ap.parse_args(argv)
    exempt = 5 if a.knots >= 60 else max(1, round(5 * a.knots / 60))
    spec = GaitSpec(knots=a.knots, exempt=exempt, friction=a.friction,
                    torque_bound=a.torque_bound, knee_limit=a.knee_limit)
    opts = solver_options(spec, krylov_steps=a.krylov)
    rows = []
    for s in a.sets:
        t0 = time.perf_counter()
        sol = optimize(model.paper_params(s), spec, options=opts)
        paper = float(model.PAPER_COT[s])
        rows.append({"set": s, "status": sol.status, "converged": sol.converged,
                     "iterations": sol.iterations, "cot": sol.cot,
                     "cot_unregularised": sol.cot_unregularised, "paper_cot": paper,
                     "ratio": sol.cot / paper, "max_violation": sol.report.max_violation,
                     "max_abs_torque_Nm": float(abs(sol.u).max()),
                     "solve_seconds": sol.solve_seconds,
                     "wall_seconds_incl_compile": time.perf_counter() - t0})
        print(f"set {s}: {sol.message()}", flush=True)
    lines = ["| set | status | iterations | COT | COT (unreg.) | paper | ratio | max abs torque (N m) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['set']} | {r['status']} | {r['iterations']} | {r['cot']:.4f} | "
                     f"{r['cot_unregularised']:.4f} | {r['paper_cot']:.4f} | {r['ratio']:.2f} | "
                     f"{r['max_abs_torque_Nm']:.0f} |")
    table = "\n".join(lines)
    print(table)
    atomic_write_json(a.out, {"spec": spec.options_summary(), "kkt_solver": repr(opts.kkt_solver),
                              "rows": rows, "markdown": table,
                              "versions": package_versions()})
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
