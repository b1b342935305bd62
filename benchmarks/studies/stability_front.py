"""The price of stability with the gait free: COT against lambda for one mass set.

For the masses of paper set `set`: a multi-start search (`starts` starts of
the seeded family), then a chain of `jaxbiped.optimize_stable` solves with a
falling bound lambda <= lambda_max (each of `lambda_max`, wn free in
`wn_range`), each solve started from the previous one's gait and the first
from the lowest-COT optimum of the search that is already stable on its own
orbit (lambda < 1 at one of five gains of the range). Every point of the
chain is a converged gait of the NLP; beside its COT and lambda: the
simulated COT, the gain, and the push margins at that gain (`push_margins`:
recovered = no fall in 20 steps and back within 1e-3 of x*). The search's
optima with a fixed point on their own orbit are drawn beside the chain
(`docs/figures/stability_front_set<K>.png`). Each point is kept as it
finishes (an interrupted run resumes).

    python -m benchmarks stability_front
"""

from __future__ import annotations

import hashlib
import json
import math
import pickle
import sys
from pathlib import Path

import numpy as np

import jaxbiped as jb
from jaxbiped.codesign import gait_lambda
from jaxbiped.codesign.stable_gait import orbit_lambda
from jaxbiped.io import atomic_write_bytes, atomic_write_json
from jaxbiped.studies.push_margin import push_margins

from ..specs import scaled_spec
from ..tables import fmt, md_table

NAME = "stability_front"
COMPARES = (
    "for set 5's masses, the gait of least COT at each bound lambda <= 0.5, 0.4, 0.3, 0.2, 0.1 "
    "(jaxbiped.optimize_stable, a warm-started chain, wn free in 60..100) beside the optima of "
    "an 8-start multi-start search: COT, simulated COT, lambda, wn and push margins."
)
FULL = {
    "set": 5,
    "knots": 60,
    "lambda_max": [0.5, 0.4, 0.3, 0.2, 0.1],
    "wn_range": [60.0, 100.0],
    "starts": 8,
}
QUICK = {"set": 5, "knots": 20, "lambda_max": [0.9, 0.7], "wn_range": [60.0, 100.0], "starts": 2}

ROOT = Path(__file__).resolve().parents[2]
FIGURES = ROOT / "docs" / "figures"


def _gains(wn_range):
    return [float(w) for w in np.linspace(*wn_range, 5)]


def _point(params, sol, wn, extra=None) -> dict:
    n = sol.spec.knots
    gait = (sol.t, sol.q, sol.dq, sol.u[:n])
    lam = orbit_lambda(params, sol, wn)
    _, cot_sim, _, _ = gait_lambda(params, *gait, wn=wn)
    m = push_margins(params, *gait, [wn])
    found = bool(m.fixed_point_found[0]) and math.isfinite(lam)
    return (extra or {}) | {
        "cot_opt": float(sol.cot),
        "max_violation": float(sol.report.max_violation),
        "wn": float(wn),
        "lambda": lam if math.isfinite(lam) else None,
        "cot_sim": float(cot_sim) if math.isfinite(lam) else None,
        "push_margins_Ns": {
            p: float(m.margins[0, j]) if found else None for j, p in enumerate(m.points)
        },
    }


def run(set, knots, lambda_max, wn_range, starts):  # noqa: A002  (the study's own word)
    settings = dict(set=set, knots=knots, lambda_max=lambda_max, wn_range=wn_range, starts=starts)
    key = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:12]
    folder = ROOT / "benchmarks" / "results" / "checkpoints" / f"front-{key}"
    params, spec = jb.paper_params(set), scaled_spec(knots)
    search = jb.multistart(params, spec, starts=starts, seed=0)
    gains = _gains(wn_range)
    optima = []
    for o in search.optima:
        lams = [orbit_lambda(params, o.solution, w) for w in gains]
        i = int(np.argmin(lams))
        optima.append({"rank": o.rank, "cot_opt": o.cot, "lambda": lams[i], "wn": gains[i]})
    stable = [o for o in optima if o["lambda"] < 1]
    out = {"set": set, "knots": knots, "wn_range": wn_range, "starts": starts}
    for o in optima:
        if math.isfinite(o["lambda"]):
            sol = search.optima[o["rank"]].solution
            _, cot_sim, _, _ = gait_lambda(params, sol.t, sol.q, sol.dq, sol.u[:knots], wn=o["wn"])
            o["cot_sim"] = float(cot_sim)
        o["lambda"] = o["lambda"] if math.isfinite(o["lambda"]) else None
    out["optima"] = optima
    if not stable:
        return out | {"chain": [], "start": "no optimum of the search is stable on its own orbit"}
    start = stable[0]
    out["start"] = (
        f"optimum {start['rank']} (COT {start['cot_opt']:.4f}, lambda {start['lambda']:.3f})"
    )
    sol = search.optima[start["rank"]].solution
    chain = []
    for bound in lambda_max:
        path = folder / f"lambda_max_{bound:g}.json"
        gait = path.with_suffix(".pkl")  # the gait the next bound starts from
        if path.exists() and gait.exists():
            print(f"  lambda <= {bound:g}: loaded from {path}", file=sys.stderr, flush=True)
            row = json.loads(path.read_text())
            chain.append(row)
            if not row["converged"]:
                break
            sol = pickle.loads(gait.read_bytes())
            continue
        r = jb.optimize_stable(
            params,
            spec,
            jb.Stability(lambda_max=bound, wn=tuple(wn_range)),
            sol,
            progress=lambda line, b=bound: print(
                f"  lambda <= {b:g}: {line}", file=sys.stderr, flush=True
            ),
        )
        row = _point(
            params,
            r.solution,
            r.wn,
            {"lambda_max": bound, "status": r.status, "converged": r.converged},
        )
        row |= {"outer_iterations": len(r.history), "seconds": r.seconds}
        atomic_write_bytes(gait, pickle.dumps(r.solution))
        atomic_write_json(path, row)
        chain.append(row)
        if not r.converged:
            break  # the next bound would start from a gait that missed this one
        sol = r.solution
    out["chain"] = chain
    _figure(out, FIGURES / f"stability_front_set{set}{'' if knots == 60 else f'_n{knots}'}.png")
    return out


def _figure(res, path):
    from jaxbiped.plots import finish_figure, pyplot

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    opt = [o for o in res["optima"] if o.get("cot_sim") is not None]
    ax.scatter(
        [o["lambda"] for o in opt],
        [o["cot_sim"] for o in opt],
        c="0.6",
        label="multi-start optima (own orbit, best gain)",
    )
    ch = [c for c in res["chain"] if c["converged"] and c["cot_sim"] is not None]
    ax.plot(
        [c["lambda"] for c in ch],
        [c["cot_sim"] for c in ch],
        "o-",
        color="C0",
        label="optimize_stable, lambda <= bound",
    )
    for c in ch:
        ax.annotate(f"{c['lambda_max']:g}", (c["lambda"], c["cot_sim"]), fontsize=7)
    ax.set_xscale("log")
    ax.axvline(1.0, color="0.8", lw=0.8)
    ax.set_xlabel("lambda (own orbit)")
    ax.set_ylabel("simulated COT")
    ax.set_title(f"set {res['set']}, N = {res['knots']}: the price of stability", fontsize=9)
    ax.legend(fontsize=7)
    finish_figure(fig, path)


def table(res):
    head = ["bound", "status", "outer iterations", "time (s)", "wn", "COT", "COT_sim", "lambda"]
    head += ["margins hip/knee/torso (N s)"]
    rows = []
    for c in res.get("chain", []):
        m = c["push_margins_Ns"]
        rows.append(
            (
                f"{c['lambda_max']:g}",
                c["status"],
                c["outer_iterations"],
                f"{c['seconds']:.1f}",
                f"{c['wn']:.0f}",
                fmt(c["cot_opt"], 4),
                fmt(c["cot_sim"], 4),
                fmt(c["lambda"], 3),
                "/".join("-" if m[p] is None else f"{m[p]:.1f}" for p in m),
            )
        )
    best = min(res["optima"], key=lambda o: o["cot_opt"]) if res["optima"] else None
    lead = (
        f"Set {res['set']}, N = {res['knots']}, wn free in "
        f"{res['wn_range'][0]:g}..{res['wn_range'][1]:g}; the chain starts from {res['start']}"
    )
    if best is not None:
        lam = "no fixed point" if best["lambda"] is None else f"lambda {best['lambda']:.3f}"
        lead += f"; the search's lowest COT: {best['cot_opt']:.4f} ({lam})"
    return lead + ".\n\n" + md_table(head, rows)


def headline(res):
    ch = [c for c in res.get("chain", []) if c["converged"]]
    if not ch:
        return "no bound reached"
    lo, hi = ch[-1], ch[0]
    return (
        f"set {res['set']}: lambda {hi['lambda']:.2f} at COT {hi['cot_opt']:.4f} down to "
        f"{lo['lambda']:.2f} at COT {lo['cot_opt']:.4f}"
    )
