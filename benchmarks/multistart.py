"""The multi-start search: jaxbiped and IPOPT from the same K starts, with the closed loop of every optimum.

For each paper mass set, in one run, from the K starts of
`jaxbiped.gait.start_family` (start 0 the default guess), with the same
continuation stages (u^2, then COT with eps^2 = 1, 0.3, 0.1, 0.03, 0.01):

- jaxbiped: `jaxbiped.gait.multistart` as a loop (every set), as one
  vmapped batch (the sets of `batch_sets`) and on a pool of `workers` local
  processes (every set, when `workers` > 1; timed after a first run has
  compiled in every worker); solve time after compilation, compile time
  apart. Each is one run of the K solves (K solves are tens of
  seconds to minutes: no medians of repeated runs here; per-solve timing with
  medians is in `gait_vs_ipopt`);
- IPOPT strong (`support.casadi_biped.gait.GaitSolver("strong")`: per-block
  exact derivatives, generated C, MUMPS) from each of the same starts, with
  jaxbiped's iteration limit per stage (1000).

Each solver's converged starts (max violation <= 1e-8) are grouped into
distinct optima by the same rule (`jaxbiped.gait.distinct_optima`), and every
distinct optimum of either solver gets the same closed-loop check
(`jaxbiped.studies.optima`: lambda and COT_sim at wn 60..100, a 10-step walk
from its own initial state, the three 10 N s pushes).

    python -m benchmarks multistart
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
import time
from pathlib import Path

import numpy as np

import jaxbiped  # noqa: F401  (float64)
from jaxbiped import model
from jaxbiped.atomic import atomic_write_json
from jaxbiped.gait import GaitSpec, distinct_optima, multistart, start_family
from jaxbiped.gait import transcription as tr
from jaxbiped.gait.multistart import VIOLATION_TOL
from jaxbiped.studies.optima import DEFAULT_GAINS, assess

from .tables import fmt, md_table

NAME = "multistart"
COMPARES = (
    "The multi-start search of the walking NLP (N = 60), 16 starts of the seeded family per "
    "paper set: `jaxbiped.gait.multistart` (loop, and a vmapped batch) against IPOPT strong "
    "from the same starts: distinct optima, best COT, how many walk stably, time for the 16."
)
FULL = {
    "sets": [5, 1, 2, 3, 4],
    "starts": 16,
    "knots": 60,
    "batch_sets": [5],
    "seed": 0,
    "workers": 2,
}
#: IPOPT's iteration limit per stage: jaxbiped's (`solver_options`), so that a start
#: neither solver can solve costs both the same budget
IPOPT_MAX_ITER = 1000
QUICK = {"sets": [5], "starts": 3, "knots": 20, "batch_sets": [5], "seed": 0, "workers": 2}


def _spec(knots):
    return GaitSpec(knots=knots, exempt=5 if knots >= 60 else max(1, round(5 * knots / 60)))


@dataclasses.dataclass(frozen=True)
class _Solved:
    """The few fields of a solve that `distinct_optima` and `gait_traits` read."""

    params: object
    spec: GaitSpec
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    u: np.ndarray
    cot: float


def _closed_loop(params, optima):
    """Per optimum: its COT, starts and traits, and the closed loop at each gain."""
    return [
        {
            "rank": o.rank,
            "cot": float(o.solution.cot),
            "count": o.count,
            "starts": list(o.starts),
            "traits": dataclasses.asdict(o.traits),
            **a.summary(),
        }
        for o, a in zip(optima, assess(params, optima, DEFAULT_GAINS), strict=True)
    ]


def _summary(optima_rows, per_start):
    stable = [o for o in optima_rows if o["walks_stably"]]
    return {
        "per_start": per_start,
        "converged": int(sum(r["accepted"] for r in per_start)),
        "optima": optima_rows,
        "n_optima": len(optima_rows),
        "best_cot": optima_rows[0]["cot"] if optima_rows else None,
        "n_walking_stably": len(stable),
        "best_walking_cot": stable[0]["cot"] if stable else None,
    }


def _outcome(r):
    """What a batch or pool run found: converged starts, best COT, optima, per start."""
    return {
        "converged": int(r.accepted.sum()),
        "best_cot": r.best.cot if r.best else None,
        "n_optima": len(r.optima),
        "cot": [s.cot for s in r.solutions],
        "iterations": [s.iterations for s in r.solutions],
    }


def _batch(params, spec, starts, seed):
    t0 = time.perf_counter()
    b = multistart(params, spec, starts=starts, seed=seed, mode="batch")
    return {
        "solve_seconds": b.solve_seconds,
        "wall_seconds": time.perf_counter() - t0,
        "compile_seconds": b.compile_seconds,
        **_outcome(b),
    }


def _pool(params, spec, starts, seed, workers):
    """The K starts on `workers` local processes, timed after every worker has
    compiled (a first run of `workers` starts warms them)."""
    from jaxbiped.distributed import local_pool

    with local_pool(workers) as pool:
        warm = multistart(params, spec, starts=workers, seed=seed, executor=pool)
        r = multistart(params, spec, starts=starts, seed=seed, executor=pool)
    return {
        "workers": workers,
        "solve_seconds": r.solve_seconds,
        "warmup_seconds": warm.solve_seconds,
        **_outcome(r),
    }


def _jaxbiped(params, spec, starts, seed):
    t0 = time.perf_counter()
    loop = multistart(
        params,
        spec,
        starts=starts,
        seed=seed,
        mode="loop",
        progress=lambda line: print(f"  jaxbiped {line}", file=sys.stderr, flush=True),
    )
    loop_wall = time.perf_counter() - t0
    # solve times exclude compilation (timed apart by `optimize`)
    single = loop.solutions[0]
    per_start = loop.per_start()
    row = _summary(_closed_loop(params, loop.optima), per_start)
    row |= {
        "loop_solve_seconds": loop.solve_seconds,
        "loop_wall_seconds": loop_wall,
        "loop_compile_seconds": loop.compile_seconds,
        "single_solve_seconds": single.solve_seconds,
    }
    return row


def _ipopt(solver, params, spec, guesses):
    masses = np.asarray(params.masses)
    sols, per_start, seconds = [], [], 0.0
    t = np.linspace(0.0, float(spec.duration), spec.knots + 1)
    for i, g in enumerate(guesses):
        s = solver.solve(masses, w0=np.asarray(tr.flatten(g)))
        print(
            f"  IPOPT start {i}: {'converged' if s.success else 'failed'}, {s.iters} iterations, "
            f"COT {s.cot_reg:.5f}, {s.solve_time:.1f} s",
            file=sys.stderr,
            flush=True,
        )
        arr = s.arrays(spec.knots, float(spec.duration))
        viol = float(s.violation["max"])
        ok = bool(s.success) and viol <= VIOLATION_TOL
        seconds += s.solve_time
        sols.append(
            _Solved(params, spec, t, arr["q"], arr["dq"], arr["u"][: spec.knots], float(s.cot_reg))
        )
        per_start.append(
            {
                "start": i,
                "status": "converged" if s.success else "failed",
                "accepted": ok,
                "iterations": int(s.iters),
                "cot": float(s.cot_reg),
                "cot_unregularised": float(s.cot_abs),
                "max_violation": viol,
                "solve_seconds": float(s.solve_time),
            }
        )
    accepted = np.array([r["accepted"] for r in per_start])
    optima = distinct_optima(sols, accepted)
    row = _summary(_closed_loop(params, optima), per_start)
    row["solve_seconds"] = seconds
    row["iterations"] = int(sum(r["iterations"] for r in per_start))
    row["seconds_per_iteration"] = seconds / max(row["iterations"], 1)
    return row


def _checkpoint(settings: dict) -> Path:
    """The folder of this configuration's finished sets (git-ignored)."""
    key = hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:12]
    return Path(__file__).resolve().parent / "results" / "checkpoints" / f"multistart-{key}"


def _stage(folder: Path, name: str, fn):
    """`fn()`'s JSON-ready result, loaded from `folder/name.json` when an earlier run saved it."""
    path = folder / f"{name}.json"
    if path.exists():
        print(f"  {name}: loaded from {path}", file=sys.stderr, flush=True)
        return json.loads(path.read_text())
    out = fn()
    atomic_write_json(path, out)
    return out


def run(sets, starts, knots, batch_sets, seed, workers=2):
    from support.casadi_biped import gait as cg

    spec = _spec(knots)
    # each set's results are kept as they finish: an interrupted run resumes
    folder = _checkpoint(
        dict(
            starts=starts,
            knots=knots,
            seed=seed,
            gains=list(DEFAULT_GAINS),
            ipopt_max_iter=IPOPT_MAX_ITER,
        )
    )
    folder.mkdir(parents=True, exist_ok=True)
    solver = cg.GaitSolver("strong", N=knots, ipopt_options={"max_iter": IPOPT_MAX_ITER})
    rows = []
    for k in sets:
        p = model.paper_params(k)
        j = _stage(folder, f"set{k}_jaxbiped", lambda p=p: _jaxbiped(p, spec, starts, seed))
        i = _stage(
            folder,
            f"set{k}_ipopt",
            lambda p=p: _ipopt(solver, p, spec, start_family(p, spec, starts, seed)),
        )
        if k in batch_sets:
            j = dict(
                j, batch=_stage(folder, f"set{k}_batch", lambda p=p: _batch(p, spec, starts, seed))
            )
        if workers > 1:
            j = dict(
                j,
                pool=_stage(
                    folder,
                    f"set{k}_pool{workers}",
                    lambda p=p: _pool(p, spec, starts, seed, workers),
                ),
            )
        rows.append({"set": k, "jaxbiped": j, "ipopt_strong": i})
        print(
            f"set {k}: jaxbiped {j['converged']}/{starts} converged, {j['n_optima']} optima, "
            f"best COT {fmt(j['best_cot'], 4)}, {j['n_walking_stably']} walk stably, "
            f"loop {j['loop_solve_seconds']:.1f} s"
            + (f", batch {j['batch']['solve_seconds']:.1f} s" if "batch" in j else "")
            + (f", {workers} processes {j['pool']['solve_seconds']:.1f} s" if "pool" in j else "")
            + f" | IPOPT {i['converged']}/{starts}, {i['n_optima']} optima, best COT "
            f"{fmt(i['best_cot'], 4)}, {i['n_walking_stably']} walk stably, {i['solve_seconds']:.1f} s",
            flush=True,
        )
    return {
        "starts": starts,
        "seed": seed,
        "gains": list(DEFAULT_GAINS),
        "options": spec.options_summary(),
        "setup_seconds_ipopt": float(solver.setup_s),
        "ipopt_max_iter_per_stage": IPOPT_MAX_ITER,
        "sets": rows,
    }


#: Results saved before the assessment recorded the orbit (`on_orbit`) tell the
#: gait's own orbit by its COT: on it COT_sim is 1.05-1.25 COT_opt over wn 60..100
#: (the full reproduction's closed-loop tables), on the other orbits the closed loop
#: settles on 6-11 COT_opt, or negative (a step backwards).
OWN_ORBIT_COT_RATIO = 1.5


def own_orbit_stable(o) -> list:
    """Per gain: lambda < 1 on the gait's own orbit (`on_orbit`, or the COT test)."""
    lam = o["lambda"]
    if "on_orbit" in o:
        return [
            bool(on and x is not None and x < 1) for x, on in zip(lam, o["on_orbit"], strict=True)
        ]
    return [
        bool(x is not None and c is not None and x < 1 and 0 < c <= OWN_ORBIT_COT_RATIO * o["cot"])
        for x, c in zip(lam, o["cot_sim"], strict=True)
    ]


def _stable_counts(solver_row):
    stable = [o for o in solver_row["optima"] if any(own_orbit_stable(o))]
    return len(stable), (stable[0]["cot"] if stable else None)


def table(res):
    rows = []
    for r in res["sets"]:
        j, i = r["jaxbiped"], r["ipopt_strong"]
        (nj, bj), (ni, bi) = _stable_counts(j), _stable_counts(i)
        b, pl = j.get("batch"), j.get("pool")
        rows.append(
            (
                r["set"],
                f"{j['converged']} / {i['converged']}",
                f"{j['n_optima']} / {i['n_optima']}",
                f"{fmt(j['best_cot'], 4)} / {fmt(i['best_cot'], 4)}",
                f"{j['n_walking_stably']} / {i['n_walking_stably']}",
                f"{nj} / {ni}",
                f"{fmt(bj, 4)} / {fmt(bi, 4)}",
                f"{fmt(j['loop_solve_seconds'])} / {fmt(i['solve_seconds'])}",
                fmt(b["solve_seconds"]) if b else "-",
                fmt(pl["solve_seconds"]) if pl else "-",
                fmt(j["loop_solve_seconds"] / j["single_solve_seconds"]),
                fmt(pl["solve_seconds"] / j["single_solve_seconds"]) if pl else "-",
            )
        )
    return (
        f"{res['starts']} starts of the seeded family (seed {res['seed']}) per set; each cell "
        "jaxbiped / IPOPT strong. Converged: max violation <= 1e-8. A stable fixed point: "
        "lambda < 1 at some wn in 60..100 on a fixed point found from the optimum's start, on "
        "any orbit; on their own orbit: that fixed point is the gait's (where the results "
        "predate the orbit record, `on_orbit`, told by its COT_sim <= "
        f"{OWN_ORBIT_COT_RATIO} COT_opt: `own_orbit_stable`). Time: the solves after compilation (jaxbiped loop / IPOPT); batch: "
        "jaxbiped's vmapped batch; processes: the starts on a pool of local processes, one per "
        "core, after each has compiled; K / 1: the loop's (or the pool's) time over one solve "
        "from the default guess."
        + (
            f" Sets not yet run: {', '.join(map(str, res['sets_pending']))} (the run resumes "
            "from its saved sets)."
            if res.get("sets_pending")
            else ""
        )
        + "\n\n"
        + md_table(
            [
                "set",
                "converged",
                "distinct optima",
                "best COT",
                "a stable fixed point",
                "stable on their own orbit",
                "best COT stable on its orbit",
                "time (s)",
                "batch (s)",
                "processes (s)",
                "K / 1",
                "K / 1, processes",
            ],
            rows,
        )
    )


def headline(res):
    r = res["sets"]
    wins = sum(
        x["jaxbiped"]["best_cot"] is not None
        and (
            x["ipopt_strong"]["best_cot"] is None
            or x["jaxbiped"]["best_cot"] <= x["ipopt_strong"]["best_cot"]
        )
        for x in r
    )
    walk = sum(_stable_counts(x["jaxbiped"])[0] > 0 for x in r)
    return (
        f"{len(r)} sets, {res['starts']} starts: jaxbiped's best COT <= IPOPT's on {wins}; "
        f"an optimum stable on its own orbit on {walk}"
    )
