"""Sweep throughput: P mass distributions around set 5, solved four ways in one run.

(a) `jaxbiped.sweep_gaits`: one batched (vmapped) solve for all points;
(a') `jaxbiped.sweep_gaits(chunk=device count)`: one point per device at a
    time, each device running the unbatched solve (on a CPU host: one point
    after another), still resumable;
(b) a Python loop of `jaxbiped.optimize`, one point at a time;
(c) a Python loop of IPOPT solves (the strong CasADi baseline of
    `support/casadi_biped`: mapped SX, generated C, MUMPS) on the same
    formulation.

Every point is warm-started (primal and dual) from each solver's own set-5
optimum and solves the final stage (COT, eps^2 = 0.01), as a sweep around a
solved design does (jaxbiped: barrier 1e-8, bound push 1e-8, falling back
to 1e-4 then 1e-2, `WARM_RESOLVE`; IPOPT: its warm-start options, mu_init
1e-8 (`RESOLVE_MU_INIT`), pushes 1e-8). Masses: femur and tibia each scaled by
a factor in [0.8, 1.2] (a deterministic grid), the torso takes the rest of
70 kg. Compile/setup time is reported separately from solve time; solves
per second count solve time only and, separately, wall time including
compilation; each point's iteration count is kept for (a), (a') and (b).

    python -m benchmarks sweep_throughput
"""

from __future__ import annotations

import dataclasses
import time

import jax
import numpy as np

import jaxbiped as jb
from jaxbiped.gait import transcription as tr
from jaxbiped.gait.optimize import WARM_RESOLVE, solver_options
from jaxbiped.model.params import PAPER_MASS_SETS

from .tables import fmt, md_table

NAME = "sweep_throughput"
COMPARES = (
    "P warm gait re-solves around set 5 (femur and tibia masses scaled on a grid in "
    "[0.8, 1.2], total 70 kg), each from its solver's own set-5 optimum: one vmapped "
    "`sweep_gaits` batch, `sweep_gaits(chunk=devices)`, a Python loop of `optimize`, and a "
    "Python loop of IPOPT strong re-solves; solves per second with and without compilation."
)
FULL = {"knots": 60, "points": 32}
QUICK = {"knots": 20, "points": 2}


def mass_grid(points: int) -> np.ndarray:
    """(P, 5) masses around set 5: femur and tibia scaled on a grid in [0.8, 1.2], total 70 kg."""
    side = int(np.ceil(np.sqrt(points)))
    f = np.linspace(0.8, 1.2, side)
    pairs = [(a, b) for a in f for b in f][:points]
    base = np.array(PAPER_MASS_SETS[5])
    out = []
    for a, b in pairs:
        femur, tibia = base[0] * a, base[2] * b
        out.append([femur, femur, tibia, tibia, 70.0 - 2 * femur - 2 * tibia])
    return np.array(out)


def _summary(name, statuses, cots, solve_s, compile_s, wall_s, iterations=None):
    conv = [s == "converged" for s in statuses]
    extra = {} if iterations is None else dict(iterations=[int(i) for i in iterations])
    return dict(
        method=name,
        points=len(statuses),
        converged=int(sum(conv)),
        statuses=list(statuses),
        **extra,
        cot=[float(c) for c in cots],
        solve_seconds=solve_s,
        compile_seconds=compile_s,
        wall_seconds=wall_s,
        solves_per_second=len(statuses) / solve_s if solve_s > 0 else None,
        solves_per_second_with_compile=len(statuses) / wall_s if wall_s > 0 else None,
    )


def resolve_continuation(warm_mu=None):
    """`WARM_RESOLVE`, with its first barrier replaced by `warm_mu` if given."""
    return WARM_RESOLVE if warm_mu is None else dataclasses.replace(WARM_RESOLVE, warm_mu=warm_mu)


def run_batched(masses, spec, anchor, cold, chunk=None, options=None, warm_mu=None):
    t0 = time.perf_counter()
    # warm: the same start settings as the loop's `optimize(init=anchor)` (WARM_RESOLVE)
    sw = jb.sweep_gaits(
        masses,
        spec,
        init=None if cold else anchor,
        progress=False,
        continuation=None if cold else resolve_continuation(warm_mu),
        chunk=chunk,
        options=options,
    )
    wall = time.perf_counter() - t0
    name = (
        "jaxbiped sweep_gaits (vmap)"
        if chunk is None
        else f"jaxbiped sweep_gaits, chunk={chunk} (one point per device, unbatched)"
    )
    out = _summary(
        name, sw.status, sw.cot, sw.wall_seconds, sw.compile_seconds, wall, sw.iterations
    )
    out["attempts"] = sw.attempts.tolist()  # runs of the schedule per point (1: no fallback)
    return out, sw


def run_loop(masses, spec, anchor, cold, options=None, warm_mu=None):
    t0 = time.perf_counter()
    statuses, cots, iters, solve = [], [], [], 0.0
    compile_s = 0.0
    for m in masses:
        # warm: one stage from the anchor's primal and dual (optimize's default for a GaitSolution init)
        sol = jb.optimize(
            jb.from_masses(m),
            spec,
            init=None if cold else anchor,
            options=options,
            continuation=None if cold else resolve_continuation(warm_mu),
        )
        statuses.append(sol.status)
        cots.append(sol.cot)
        iters.append(sol.iterations)
        solve += sol.solve_seconds
        compile_s += sol.compile_seconds if np.isfinite(sol.compile_seconds) else 0.0
    wall = time.perf_counter() - t0
    return _summary("jaxbiped optimize, Python loop", statuses, cots, solve, compile_s, wall, iters)


def run_ipopt(masses, spec, cold, warm_mu=None):
    from support.casadi_biped import gait as cg

    n = spec.knots
    t0 = time.perf_counter()
    solver = cg.GaitSolver("strong", N=n)
    setup = time.perf_counter() - t0
    p5 = jb.paper_params(5)
    w0 = np.asarray(tr.flatten(jb.default_guess(p5, spec)))
    ta = time.perf_counter()
    anchor = solver.solve(np.asarray(p5.masses), w0=w0)
    anchor_s = time.perf_counter() - ta
    statuses, cots, solve = [], [], 0.0
    for m in masses:
        if cold:
            w = np.asarray(tr.flatten(jb.default_guess(jb.from_masses(m), spec)))
            sol = solver.solve(m, w0=w)
        else:
            sol = solver.solve(
                m,
                stages=(cg.DEFAULT_STAGES[-1],),
                x0=anchor.x,
                lam_x0=anchor.lam_x,
                lam_g0=anchor.lam_g,
                mu_init=cg.RESOLVE_MU_INIT if warm_mu is None else warm_mu,
            )
        statuses.append("converged" if sol.success else sol.stages[-1].status)
        cots.append(sol.cot_reg)
        solve += sol.solve_time
    wall = time.perf_counter() - t0 - anchor_s
    out = _summary(
        "IPOPT (CasADi strong, C + MUMPS), Python loop", statuses, cots, solve, setup, wall
    )
    out["anchor"] = dict(
        status="converged" if anchor.success else "failed",
        cot=float(anchor.cot_reg),
        seconds=anchor_s,
    )
    return out


def run(knots, points, cold=False, warm_mu=None):
    spec = jb.GaitSpec(knots=knots, exempt=5)  # the CasADi baseline exempts 5 knots at each end
    masses = mass_grid(points)
    opts = solver_options(spec)
    results = {}
    t0 = time.perf_counter()
    anchor = jb.optimize(jb.paper_params(5), spec)
    results["jaxbiped_anchor"] = dict(
        status=anchor.status,
        cot=anchor.cot,
        seconds=time.perf_counter() - t0,
        compile_seconds=anchor.compile_seconds,
    )
    print(f"jaxbiped set-5 anchor: {anchor.message()}", flush=True)
    results["batched"], _ = run_batched(masses, spec, anchor, cold, options=opts, warm_mu=warm_mu)
    print("batched done", flush=True)
    # one point per device at a time: no lockstep with the slowest point
    results["chunked"], _ = run_batched(
        masses, spec, anchor, cold, chunk=len(jax.devices()), options=opts, warm_mu=warm_mu
    )
    print("chunked done", flush=True)
    results["loop"] = run_loop(masses, spec, anchor, cold, options=opts, warm_mu=warm_mu)
    print("loop done", flush=True)
    results["ipopt"] = run_ipopt(masses, spec, cold, warm_mu=warm_mu)
    print("ipopt done", flush=True)
    return dict(
        knots=knots,
        points=points,
        kkt_solver=repr(opts.kkt_solver),
        warm_mu=resolve_continuation(warm_mu).warm_mu,
        start="cold" if cold else "warm from set-5 optimum",
        masses=masses.tolist(),
        results=results,
        devices=[str(d) for d in jax.devices()],
    )


def table(res):
    rows = []
    for key in ("batched", "chunked", "loop", "ipopt"):
        r = res["results"].get(key)
        if r is None:
            continue
        it = r.get("iterations")
        its = f"{sum(it)} / {int(np.median(it))} / {max(it)}" if it else "-"
        rows.append(
            (
                r["method"],
                f"{r['converged']}/{r['points']}",
                its,
                fmt(r["solve_seconds"]),
                fmt(r["compile_seconds"]),
                fmt(r["wall_seconds"]),
                fmt(r["solves_per_second"]),
                fmt(r["solves_per_second_with_compile"]),
            )
        )
    return (
        f"N = {res['knots']}, {res['points']} points, {res['start']} (first barrier "
        f"{fmt(res['warm_mu'])}).\n\n"
        + md_table(
            [
                "method",
                "converged",
                "iterations sum / median / max",
                "solve (s)",
                "compile or setup (s)",
                "wall (s)",
                "solves/s",
                "solves/s incl. compile",
            ],
            rows,
        )
    )


def headline(res):
    r = res["results"]
    return (
        f"{res['points']} re-solves at N = {res['knots']}: vmapped batch "
        f"{fmt(r['batched']['solve_seconds'])} s, IPOPT loop {fmt(r['ipopt']['solve_seconds'])} s, "
        f"`optimize` loop {fmt(r['loop']['solve_seconds'])} s"
    )
