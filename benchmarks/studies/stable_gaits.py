"""Stability-constrained gaits of the five paper sets beside their COT optima.

For each set: a multi-start search (`starts` starts of the seeded family),
then `jaxbiped.optimize_stable` with lambda <= `lambda_max` and wn free in
`wn_range` from up to three of its optima: the lowest-COT one whose closed
loop has a fixed point in the range, the lowest-COT one already stable there
(lambda < 1), and the one of least lambda; the converged result of lower COT
is kept (if none converged, the one of least lambda). The best optimum of
the search is the "COT optimum" it is compared with. Both gaits are then
checked in closed loop at the gain the constrained solve ended on: lambda on the gait's own orbit (Newton from its
first state), a walk of `walk_steps` steps from that state, 10 N s pushes at
the hip, the stance knee and the torso (`gain_study`), and the push margins by
bisection (`push_margins`, its defaults: recovered = no fall in 20 steps and
back within 1e-3 of x*). Each set's results are kept as they finish (an
interrupted run resumes).

    python -m benchmarks stable_gaits
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from pathlib import Path

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxbiped as jb
from jaxbiped import simulate as sim
from jaxbiped.codesign import gait_lambda
from jaxbiped.codesign.stable_gait import orbit_lambda
from jaxbiped.control import PFL, Reference
from jaxbiped.io import atomic_savez, atomic_write_json
from jaxbiped.studies.closed_loop import gain_study
from jaxbiped.studies.push_margin import push_margins

from ..specs import scaled_spec
from ..tables import fmt, md_table

NAME = "stable_gaits"
COMPARES = (
    "each paper set's COT-optimal gait beside the gait of least COT with lambda <= 0.5 at a "
    "gain in 60..100 (jaxbiped.optimize_stable): COT, simulated COT, lambda, a 20-step walk, "
    "10 N s pushes and push margins at that gain."
)
FULL = {
    "sets": [1, 2, 3, 4, 5],
    "knots": 60,
    "lambda_max": 0.5,
    "wn_range": [60.0, 100.0],
    "starts": 16,
}
QUICK = {"sets": [5], "knots": 20, "lambda_max": 0.9, "wn_range": [60.0, 100.0], "starts": 2}
WALK_STEPS = 20
#: the two gaits of each set of the full run, for `jaxbiped stability --gait`
#: and the notebooks (other settings keep theirs with their checkpoints)
GAITS = Path(__file__).resolve().parents[1] / "results" / "stable_gaits"
#: a step that touches down before this fraction of T ended mid-swing
EARLY = 0.75


def _closed_loop(params, sol, wn) -> dict:
    n = sol.spec.knots
    gait = (sol.t, sol.q, sol.dq, sol.u[:n])
    lam = orbit_lambda(params, sol, wn)  # on the gait's own orbit, as constrained
    _, cot_sim, found, x_star = gait_lambda(params, *gait, wn=wn)
    ok = math.isfinite(lam)
    (row,) = gain_study(params, *gait, [wn], warmup_steps=WALK_STEPS, push_steps=12)
    m = push_margins(params, *gait, [wn])
    return {
        "cot_opt": float(sol.cot),
        "max_violation": float(sol.report.max_violation),
        "lambda": lam if ok else None,
        "cot_sim": float(cot_sim) if ok else None,
        "walks": not row["walk_from_nominal_fell"],
        "push_10Ns_recovered": {p: row[f"push_{p}_recovered"] for p in ("hip", "knee", "torso")},
        "push_10Ns_walks": _push_walks(params, sol, wn, x_star) if bool(found) else None,
        "push_margins_Ns": {
            p: float(m.margins[0, j]) if m.fixed_point_found[0] else None
            for j, p in enumerate(m.points)
        },
    }


def _push_walks(params, sol, wn, xs, impulse=10.0, steps=12) -> dict:
    """How the walk after each push goes, from the fixed point `xs` (10,) that
    Newton finds from the gait's first state: per step until the fall, the
    duration / T and the step length / stride, and the first step that touched
    down before `EARLY` T (the swing foot meeting the ground mid-swing)."""
    n = sol.spec.knots
    ctrl = PFL(Reference(t=sol.t, q=sol.q, dq=sol.dq, u=sol.u[:n]), wn)
    points = sim.PUSH_POINTS
    walks = _pushed_walks(params, ctrl, xs, jnp.arange(len(points)), impulse, steps)
    T, d = float(sol.t[-1]), float(sol.spec.stride)
    out = {}
    for j, p in enumerate(points):
        fell = np.asarray(walks.fell[j])
        last = int(np.argmax(fell)) if fell.any() else steps
        dur = np.asarray(walks.duration[j])[:last] / T
        length = np.asarray(walks.step_length[j])[:last] / d
        early = np.flatnonzero(dur < EARLY)
        out[p] = {
            "fell_in_step": last if fell.any() else None,
            "first_early_touchdown_step": int(early[0]) if early.size else None,
            "duration_over_T": [round(float(v), 3) for v in dur],
            "length_over_stride": [round(float(v), 3) for v in length],
        }
    return out


@eqx.filter_jit
def _pushed_walks(params, ctrl, xs, points, impulse, steps):
    def one(point):
        push = sim.make_push(point, magnitude=impulse, time=0.1)
        return sim.walk(params, ctrl, xs, ctrl.reference.t, steps, push=push, push_step=0)

    return jax.vmap(one)(points)


def _least_lambda(params, sol, wn_range) -> float:
    """The least lambda on the gait's own orbit over five gains of the range
    (inf: no fixed point on it at any)."""
    return min(orbit_lambda(params, sol, float(wn)) for wn in np.linspace(*wn_range, 5))


def _one_set(k, knots, lambda_max, wn_range, starts, gaits: Path) -> dict:
    params = jb.paper_params(k)
    spec = scaled_spec(knots)
    search = jb.multistart(params, spec, starts=starts, seed=0)
    if search.best is None:
        return {"set": k, "start": "no start converged"}
    stability = jb.Stability(lambda_max=lambda_max, wn=tuple(wn_range))
    # the starts: the lowest-COT optimum whose closed loop has a fixed point
    # (lambda has a value), the lowest-COT one already stable (lambda < 1),
    # and the one of least lambda (the shortest way to the bound)
    lams = [_least_lambda(params, o.solution, wn_range) for o in search.optima]
    have = [i for i, lam in enumerate(lams) if math.isfinite(lam)]
    picks = have[:1] + [i for i in have if lams[i] < 1][:1]
    picks += [min(have, key=lambda i: lams[i])] if have else []
    tried = []
    for i in dict.fromkeys(picks):
        o = search.optima[i]
        r = jb.optimize_stable(
            params,
            spec,
            stability,
            o.solution,
            progress=lambda line, i=i: print(
                f"  set {k}, optimum {i}: {line}", file=sys.stderr, flush=True
            ),
        )
        tried.append((o, lams[i], r))
    out = {
        "set": k,
        "optima": len(search.optima),
        "least_lambda_of_optima": [None if math.isinf(v) else v for v in lams],
        "tried": [
            {
                "optimum": o.rank,
                "start_cot": o.cot,
                "start_least_lambda": lam,
                "status": r.status,
                "lambda": r.lam,
                "cot_opt": r.cot,
                "outer_iterations": len(r.history),
                "seconds": r.seconds,
                "history": list(r.history),
            }
            for o, lam, r in tried
        ],
    }
    if not tried:
        return out | {"start": "no optimum has a fixed point in the range"}
    done = [t for t in tried if t[2].converged]
    o, _, r = min(done, key=lambda t: t[2].cot) if done else min(tried, key=lambda t: t[2].lam)
    out |= {"start": f"optimum {o.rank} (COT {o.cot:.4f})", "wn": r.wn, "status": r.status}
    out["converged"] = r.converged
    out["cot_optimal"] = _closed_loop(params, search.best.solution, r.wn)
    out["constrained"] = _closed_loop(params, r.solution, r.wn)
    for label, sol in (("cot_optimal", search.best.solution), ("constrained", r.solution)):
        path = gaits / f"set{k}_{label}.npz"
        atomic_savez(path, t=sol.t, q=sol.q, dq=sol.dq, u=sol.u, cot=np.asarray(sol.cot))
        out[label]["file"] = str(path.relative_to(GAITS.parents[2]))
    return out


def run(sets, knots, lambda_max, wn_range, starts):
    settings = dict(sets=sets, knots=knots, lambda_max=lambda_max, wn_range=wn_range)
    settings["starts"] = starts
    key = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:12]
    folder = Path(__file__).resolve().parents[1] / "results" / "checkpoints" / f"stable-{key}"
    rows = []
    for k in sets:
        path = folder / f"set{k}.json"
        if path.exists():
            print(f"  set {k}: loaded from {path}", file=sys.stderr, flush=True)
            rows.append(json.loads(path.read_text()))
            continue
        gaits = GAITS if settings == FULL else folder / "gaits"
        row = _one_set(k, knots, lambda_max, wn_range, starts, gaits)
        atomic_write_json(path, row)
        rows.append(row)
    return {
        "knots": knots,
        "lambda_max": lambda_max,
        "wn_range": wn_range,
        "starts": starts,
        "sets": rows,
    }


def _yn(v):
    return "-" if v is None else ("yes" if v else "no")


def table(res):
    head = ["set", "gait", "wn", "COT", "COT_sim", "lambda", f"walks {WALK_STEPS}", "10 N s pushes"]
    head += ["margins hip/knee/torso (N s)"]
    rows = []
    for s in res["sets"]:
        if "constrained" not in s:
            rows.append((s["set"], f"start failed: {s['start']}", *["-"] * 7))
            continue
        for label, g in (
            ("COT optimum", s["cot_optimal"]),
            (f"lambda <= {res['lambda_max']:g}: {s['status']}", s["constrained"]),
        ):
            pushes = g["push_10Ns_recovered"]
            margins = g["push_margins_Ns"]
            rows.append(
                (
                    s["set"],
                    label,
                    f"{s['wn']:.0f}",
                    fmt(g["cot_opt"], 4),
                    fmt(g["cot_sim"], 4),
                    fmt(g["lambda"], 3),
                    _yn(g["walks"]),
                    f"{sum(map(bool, pushes.values()))}/3",
                    "/".join("-" if margins[p] is None else f"{margins[p]:.1f}" for p in margins),
                )
            )
    return (
        f"N = {res['knots']}; wn free in {res['wn_range'][0]:g}..{res['wn_range'][1]:g}; "
        "both gaits of a set at the gain the constrained solve ended on.\n\n"
        + md_table(head, rows)
        + "\n\nHow the walks after the 10 N s pushes end (from x* on the gait's own orbit; "
        "step 0 is the pushed step; a mid-swing touchdown is one before "
        f"{EARLY:g} T):\n\n" + md_table(["set", "gait", *sim.PUSH_POINTS], list(_push_rows(res)))
    )


def _push_cell(w):
    if w["fell_in_step"] is None:
        return "no fall"
    early = w["first_early_touchdown_step"]
    where = "" if early is None else f", mid-swing touchdown in step {early}"
    return f"fell in step {w['fell_in_step']}{where}"


def _push_rows(res):
    for s in res["sets"]:
        for label in ("cot_optimal", "constrained"):
            walks = s.get(label, {}).get("push_10Ns_walks")
            if walks is not None:
                cells = [_push_cell(walks[p]) for p in sim.PUSH_POINTS]
                name = (
                    "COT optimum" if label == "cot_optimal" else f"lambda <= {res['lambda_max']:g}"
                )
                yield (s["set"], name, *cells)


def headline(res):
    done = [s for s in res["sets"] if "constrained" in s]
    ok = [s for s in done if s["converged"]]
    extra = [100 * (s["constrained"]["cot_opt"] / s["cot_optimal"]["cot_opt"] - 1) for s in ok]
    span = f", {min(extra):.1f}-{max(extra):.1f} % more COT" if extra else ""
    return f"lambda <= {res['lambda_max']:g} reached on {len(ok)} of {len(done)} sets{span}"
