"""Continuation schedules of the walking NLP, jaxbiped beside IPOPT.

`iteration_anatomy` shows most iterations going into the first COT stage,
started from the u^2 optimum. This benchmark runs the whole cold solve
(default guess, N = 60) under three schedules, for both solvers, on the five
paper sets and on `random` mass distributions (seeded; legs symmetric, the
first pair of leg links 3-9 kg, the second 2-8 kg, the torso the rest of
70 kg):

- ``default``: u^2, then COT with eps^2 = 1, 0.3, 0.1, 0.03, 0.01
  (`gait.CONTINUATIONS["default"]`, `Continuation()`);
- ``no_u2``: the same COT stages without the u^2 stage
  (`CONTINUATIONS["no-u2"]`);
- ``soft``: u^2, then COT with eps^2 = 10, 3, 1, 0.3, 0.1, 0.03, 0.01
  (`CONTINUATIONS["soft"]`).

jaxbiped: `gait.optimize(..., continuation=...)` (one compiled program for
every schedule: the stage weights are traced). IPOPT strong:
`GaitSolver.solve(..., stages=...)` with the same stages, its retries of a
failed stage included. Each solve once (the schedules differ far more than
the run-to-run spread of a solve time).

    python -m benchmarks continuation_schedules
"""

from __future__ import annotations

import statistics

import numpy as np

import jaxbiped  # noqa: F401  (float64)
from jaxbiped import model
from jaxbiped.gait import CONTINUATIONS, default_guess, optimize
from jaxbiped.gait import transcription as tr

from .specs import baseline_spec
from .tables import fmt, md_table

NAME = "continuation_schedules"
COMPARES = (
    "Cold solves of the walking NLP (N = 60) under three continuation schedules (the default "
    "u^2 then COT ladder, the COT ladder without the u^2 stage, and a softer ladder from "
    "eps^2 = 10), jaxbiped beside IPOPT strong with the same stages, on the five paper sets "
    "and 32 seeded random mass distributions: status, iterations, COT, solve time."
)
FULL = {"knots": 60, "random": 32, "seed": 0}
QUICK = {"knots": 20, "random": 3, "seed": 0}

#: the benchmark's names of `jaxbiped.gait.CONTINUATIONS`
SCHEDULES = {"default": "default", "no_u2": "no-u2", "soft": "soft"}


def random_masses(count: int, seed: int) -> np.ndarray:
    """(count, 5) masses in kg: symmetric legs, torso the rest of 70 kg."""
    rng = np.random.default_rng(seed)
    a = rng.uniform(3.0, 9.0, count)
    b = rng.uniform(2.0, 8.0, count)
    return np.stack([a, a, b, b, 70.0 - 2 * a - 2 * b], axis=1)


def _ipopt_stages(continuation, spec):
    """The continuation's stages as IPOPT's (name, eps^2, COT weight, u^2 weight) tuples."""
    from support.casadi_biped import gait as cg

    return tuple(
        cg.DEFAULT_STAGES[0] if a > 0 else (f"cot_eps2={e:g}", float(e), 1000.0, 0.0)
        for a, _, e in continuation.stages(spec)
    )


def run(knots, random, seed):
    from support.casadi_biped import gait as cg

    spec = baseline_spec(knots)
    solver = cg.GaitSolver("strong", N=knots)
    problems = [(f"set {k}", np.asarray(model.paper_params(k).masses)) for k in range(1, 6)]
    problems += [(f"random {i}", m) for i, m in enumerate(random_masses(random, seed))]
    rows = []
    for name, masses in problems:
        p = model.from_masses(masses)
        w0 = np.asarray(tr.flatten(default_guess(p, spec)))
        row = {"problem": name, "masses": masses.tolist()}
        for sched, cname in SCHEDULES.items():
            cont = CONTINUATIONS[cname]
            sol = optimize(p, spec, continuation=cont)
            ip = solver.solve(masses, w0=w0, stages=_ipopt_stages(cont, spec))
            row[sched] = {
                "jaxbiped": {
                    "status": sol.status,
                    "iterations": sol.iterations,
                    "cot": sol.cot,
                    "solve_seconds": sol.solve_seconds,
                },
                "ipopt": {
                    "status": "converged" if ip.stages[-1].success else "failed",
                    "iterations": int(ip.iters),
                    "cot": float(ip.cot_reg),
                    "solve_seconds": float(ip.solve_time),
                },
            }
        rows.append(row)
        print(
            f"{name}: "
            + "; ".join(
                f"{s} {row[s]['jaxbiped']['iterations']} it {row[s]['jaxbiped']['cot']:.4f} "
                f"(IPOPT {row[s]['ipopt']['iterations']} it {row[s]['ipopt']['cot']:.4f})"
                for s in SCHEDULES
            ),
            flush=True,
        )
    return {
        "problem": f"docs/formulation.md, N = {knots}, from jaxbiped.gait.default_guess",
        "random_masses": {"count": random, "seed": seed},
        "schedules": {
            s: {
                "name": name,
                "stages_a_b_eps2": [list(w) for w in CONTINUATIONS[name].stages(spec)],
            }
            for s, name in SCHEDULES.items()
        },
        "problems": rows,
    }


def _stats(rows, sched, solver):
    runs = [r[sched][solver] for r in rows]
    ok = [x for x in runs if x["status"] == "converged"]
    return {
        "converged": len(ok),
        "median_iterations": statistics.median(x["iterations"] for x in runs),
        "median_solve_seconds": statistics.median(x["solve_seconds"] for x in runs),
        "total_solve_seconds": sum(x["solve_seconds"] for x in runs),
        "median_cot_converged": statistics.median(x["cot"] for x in ok) if ok else float("nan"),
    }


def _versus_default(rows, sched, solver):
    """(fewer iterations, lower COT) counts against the default schedule, both converged."""
    both = [
        (r[sched][solver], r["default"][solver])
        for r in rows
        if r[sched][solver]["status"] == r["default"][solver]["status"] == "converged"
    ]
    fewer = sum(a["iterations"] < b["iterations"] for a, b in both)
    lower = sum(a["cot"] < b["cot"] for a, b in both)
    return fewer, lower, len(both)


def table(res):
    rows = res["problems"]
    groups = [("paper sets", rows[:5]), ("random masses", rows[5:])]
    summary = []
    for label, group in groups:
        if not group:
            continue
        for sched in SCHEDULES:
            for solver in ("jaxbiped", "ipopt"):
                s = _stats(group, sched, solver)
                fewer, lower, both = _versus_default(group, sched, solver)
                summary.append(
                    (
                        label,
                        sched,
                        solver,
                        f"{s['converged']} / {len(group)}",
                        fmt(s["median_iterations"]),
                        fmt(s["median_solve_seconds"]),
                        fmt(s["total_solve_seconds"]),
                        fmt(s["median_cot_converged"], 4),
                        "-" if sched == "default" else f"{fewer} / {both}",
                        "-" if sched == "default" else f"{lower} / {both}",
                    )
                )
    head = md_table(
        [
            "problems",
            "schedule",
            "solver",
            "converged",
            "median iterations",
            "median solve (s)",
            "total solve (s)",
            "median COT",
            "fewer iterations than default",
            "lower COT than default",
        ],
        summary,
    )
    per = md_table(
        ["problem"] + [f"{s}: jaxbiped / IPOPT iterations, COT" for s in SCHEDULES],
        [
            [r["problem"]]
            + [
                f"{r[s]['jaxbiped']['iterations']} / {r[s]['ipopt']['iterations']}, "
                f"{fmt(r[s]['jaxbiped']['cot'], 4)} / {fmt(r[s]['ipopt']['cot'], 4)}"
                for s in SCHEDULES
            ]
            for r in rows
        ],
    )
    return (
        "The last two columns count, among the problems where both that schedule and the "
        "default converged, how often the schedule took fewer iterations and reached a lower "
        "COT.\n\n" + head + "\n\nPer problem:\n\n" + per
    )


def headline(res):
    rows = res["problems"]
    ours = {s: _stats(rows, s, "jaxbiped") for s in SCHEDULES}
    return (
        f"{len(rows)} problems, jaxbiped median iterations: "
        + ", ".join(f"{s} {fmt(v['median_iterations'])}" for s, v in ours.items())
        + "; converged: "
        + ", ".join(f"{s} {v['converged']}" for s, v in ours.items())
    )
