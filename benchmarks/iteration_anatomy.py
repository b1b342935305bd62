"""Where the iterations of the walking NLP go, jaxbiped beside IPOPT.

For each paper mass set (N = 60), from the same guess and through the same
continuation stages (u^2, then COT with eps^2 = 1, 0.3, 0.1, 0.03, 0.01), each
stage's iteration table is recorded and summarised:

- jaxbiped: `jaxbiped.gait.optimize` with the gait solver's options and
  `SolverOptions(history=...)` (`nlp.IterationHistory`);
- IPOPT strong with its barrier rule of the baseline (monotone), and the same
  build with IPOPT's adaptive barrier (``mu_strategy adaptive``, its quality
  function oracle), each stage's iterations capped at `adaptive_max_iter`
  and no retries (CasADi's ``stats()["iterations"]``).

Per stage: iterations; steps whose Hessian was perturbed by the inertia
correction; full primal steps (alpha_pr = 1) and short ones (alpha_pr <
0.1); restoration iterations (jaxbiped only: CasADi's table does not mark
them); the iterations spent at each barrier value.

The figure `docs/figures/iteration_anatomy.png` (quick runs: beside their
results file) shows each set's iterations by stage for jaxbiped and IPOPT
monotone.

    python -m benchmarks iteration_anatomy
"""

from __future__ import annotations

import statistics
from pathlib import Path

import numpy as np

import jaxbiped  # noqa: F401  (float64)
from jaxbiped import model
from jaxbiped.gait import default_guess, optimize
from jaxbiped.gait import transcription as tr
from jaxbiped.gait.optimize import solver_options

from .specs import baseline_spec
from .tables import fmt, md_table

NAME = "iteration_anatomy"
COMPARES = (
    "Where the iterations of the walking NLP's continuation go (N = 60, paper sets 1-5): per "
    "stage, iterations split into Hessian-perturbed, full and short steps, restoration and "
    "barrier values, for jaxbiped (`SolverOptions(history=...)`), IPOPT strong with the "
    "baseline's monotone barrier and IPOPT strong with its adaptive barrier, from the same "
    "guess and stages."
)
FULL = {"sets": [1, 2, 3, 4, 5], "knots": 60, "adaptive_max_iter": 1000}
ROOT = Path(__file__).resolve().parents[1]
QUICK = {"sets": [5], "knots": 20, "adaptive_max_iter": 300}


def summarise(alpha_pr, delta_w, mu, restoration=None):
    """One stage's table (row 0 is the start, no step) as counts."""
    a = np.asarray(alpha_pr, float)[1:]
    dw = np.asarray(delta_w, float)[1:]
    m = np.asarray(mu, float)[1:]
    values, counts = np.unique(np.round(np.log10(m), 2), return_counts=True) if m.size else ([], [])
    out = {
        "iterations": int(a.size),
        "hessian_perturbed": int(np.sum(dw > 0)),
        "full_steps": int(np.sum(a == 1.0)),
        "short_steps": int(np.sum(a < 0.1)),
        "median_alpha_pr": float(np.median(a)) if a.size else float("nan"),
        "iterations_per_log10_mu": {f"{v:g}": int(c) for v, c in zip(values, counts, strict=True)},
    }
    if restoration is not None:
        out["restoration"] = int(np.sum(np.asarray(restoration, bool)[1:]))
    return out


def _jaxbiped(k, knots):
    p = model.paper_params(k)
    spec = baseline_spec(knots)
    opts = solver_options(spec, history=solver_options(spec).max_iter + 1)
    sol = optimize(p, spec, options=opts)
    stages = []
    for s in sol.stages:
        h = s.history
        row = {"cost": s.cost, "eps2": s.eps2, "status": s.status}
        row |= summarise(h["alpha_primal"], h["delta_w"], h["mu"], h["restoration"])
        stages.append(row)
    return {
        "status": sol.status,
        "iterations": sol.iterations,
        "cot": sol.cot,
        "solve_seconds": sol.solve_seconds,
        "stages": stages,
    }


def _ipopt(solver, k, knots, refine):
    p = model.paper_params(k)
    w0 = np.asarray(tr.flatten(default_guess(p, baseline_spec(knots))))
    sol = solver.solve(np.asarray(p.masses), w0=w0, refine=refine)
    stages = []
    for s in sol.stages:
        t = s.table
        row = {"cost": s.name, "eps2": s.eps2, "status": s.status}
        row |= summarise(t["alpha_pr"], t["regularization_size"], t["mu"])
        stages.append(row)
    return {
        "status": "converged" if sol.stages[-1].success else "failed",
        "iterations": int(sol.iters),
        "cot": float(sol.cot_reg),
        "solve_seconds": float(sol.solve_time),
        "stages": stages,
    }


def run(sets, knots, adaptive_max_iter):
    from support.casadi_biped import gait as cg

    monotone = cg.GaitSolver("strong", N=knots)
    adaptive = cg.GaitSolver(
        "strong", N=knots, ipopt_options={"mu_strategy": "adaptive", "max_iter": adaptive_max_iter}
    )
    rows = []
    for k in sets:
        row = {
            "set": k,
            "jaxbiped": _jaxbiped(k, knots),
            "ipopt_monotone": _ipopt(monotone, k, knots, refine=2),
            "ipopt_adaptive": _ipopt(adaptive, k, knots, refine=0),
        }
        rows.append(row)
        print(
            f"set {k}: "
            + "; ".join(
                f"{name} {r['status']} {r['iterations']} it "
                f"[{', '.join(str(s['iterations']) for s in r['stages'])}]"
                for name, r in row.items()
                if name != "set"
            ),
            flush=True,
        )
    out = {
        "adaptive_max_iter_per_stage": adaptive_max_iter,
        "jaxbiped_options": "gait.solver_options (monotone barrier, GMRES KKT solve)",
        "sets": rows,
    }
    full = knots == 60
    folder = ROOT / "docs" / "figures" if full else ROOT / "benchmarks" / "results" / "quick"
    folder.mkdir(parents=True, exist_ok=True)
    figure(out, folder / "iteration_anatomy.png")
    return out


def figure(res, path=None):
    """Iterations by stage, a bar per set and solver (jaxbiped, IPOPT monotone)."""
    from jaxbiped.plots import finish_figure, pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 3.8))
    solvers = (("jaxbiped", "jaxbiped"), ("ipopt_monotone", "IPOPT"))
    labels, y = [], 0
    colours = {}
    for r in res["sets"]:
        for key, name in solvers:
            left = 0
            for s in r[key]["stages"]:
                stage = "u^2" if s["cost"].startswith("u2") else f"COT {s['eps2']:g}"
                first = stage not in colours
                if first:
                    colours[stage] = f"C{len(colours) % 10}"
                ax.barh(
                    y,
                    s["iterations"],
                    left=left,
                    color=colours[stage],
                    label=stage if first else None,
                )
                left += s["iterations"]
            labels.append(f"set {r['set']}, {name}")
            y += 1
        y += 0.5
    ticks = [i + 0.5 * (i // 2) for i in range(len(labels))]
    ax.set_yticks(ticks, labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("iterations (stages of the continuation, u^2 then COT with eps^2)")
    ax.legend(fontsize=7, ncol=2)
    ax.grid(axis="x", alpha=0.3)
    fig.tight_layout()
    return finish_figure(fig, path)


_SOLVERS = (
    ("jaxbiped", "jaxbiped"),
    ("ipopt_monotone", "IPOPT monotone"),
    ("ipopt_adaptive", "IPOPT adaptive"),
)


def table(res):
    totals = md_table(
        ["set"] + [f"{label}: status, iterations, COT, solve (s)" for _, label in _SOLVERS],
        [
            [r["set"]]
            + [
                f"{r[key]['status']}, {r[key]['iterations']}, {fmt(r[key]['cot'], 4)}, "
                f"{fmt(r[key]['solve_seconds'])}"
                for key, _ in _SOLVERS
            ]
            for r in res["sets"]
        ],
    )
    rows = []
    for r in res["sets"]:
        for key, label in _SOLVERS:
            for s in r[key]["stages"]:
                mu = ", ".join(f"{v}: {c}" for v, c in s["iterations_per_log10_mu"].items())
                rows.append(
                    (
                        r["set"],
                        label,
                        f"{s['cost']} {s['eps2']:g}",
                        s["status"],
                        s["iterations"],
                        s["hessian_perturbed"],
                        s["full_steps"],
                        s["short_steps"],
                        s.get("restoration", "-"),
                        mu,
                    )
                )
    stages = md_table(
        [
            "set",
            "solver",
            "stage",
            "status",
            "iterations",
            "Hessian perturbed",
            "alpha_pr = 1",
            "alpha_pr < 0.1",
            "restoration",
            "iterations at log10(mu)",
        ],
        rows,
    )
    return (
        "Whole continuation (IPOPT monotone retries a failed COT stage through an "
        f"intermediate eps^2; IPOPT adaptive does not, and stops a stage after "
        f"{res['adaptive_max_iter_per_stage']} iterations):\n\n"
        + totals
        + "\n\nPer stage (a stage's steps, its start not counted):\n\n"
        + stages
    )


def headline(res):
    r = res["sets"]
    ours = statistics.median(x["jaxbiped"]["iterations"] for x in r)
    mono = statistics.median(x["ipopt_monotone"]["iterations"] for x in r)
    adaptive_ok = sum(x["ipopt_adaptive"]["status"] == "converged" for x in r)
    first_cot = [
        next(s for s in x["jaxbiped"]["stages"] if s["cost"] == "cot")["iterations"]
        / max(x["jaxbiped"]["iterations"], 1)
        for x in r
    ]
    return (
        f"{len(r)} sets: median iterations jaxbiped {fmt(ours)}, IPOPT monotone {fmt(mono)}; "
        f"IPOPT adaptive converges on {adaptive_ok} of {len(r)}; the first COT stage takes "
        f"{fmt(min(first_cot) * 100)}-{fmt(max(first_cot) * 100)} % of jaxbiped's iterations"
    )
