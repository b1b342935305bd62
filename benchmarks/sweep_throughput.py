"""Sweep throughput: P mass distributions around set 5, solved four ways in one run.

(a) `jaxbiped.sweep_gaits`: one batched (vmapped) solve for all points;
(a') `jaxbiped.sweep_gaits(chunk=device count)`: one point per device at a
    time, each device running the unbatched solve (on a CPU host: one point
    after another), still resumable;
(b) a Python loop of `jaxbiped.optimize`, one point at a time;
(c) a Python loop of IPOPT solves (the strong CasADi baseline of
    `support/casadi_biped`: mapped SX, generated C, MUMPS) on the same
    formulation;
(d) the engines of `jaxbiped.distributed`: the same P points solved cold
    (the default guess and the full continuation: a study's solves of a few
    seconds each), one task per point (`sweep_gaits(executor=...)`'s
    `solve_point`), in one process, on a local pool of 2 processes and on a
    Dask LocalCluster of 2 worker processes, each after a warm-up of one
    task per worker (start, sparsity, compile). Per engine: wall time,
    points per second, and the engine's overhead per point: the time its
    workers spent, up to their last task, outside the stage solves (the
    solve's own set-up, the transfers, the scheduling and the point file
    included), and apart the idle tail of the workers that finished first.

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
    python -m benchmarks.sweep_throughput --engines [--quick]   # (d) alone: results/sweep_engines.json
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

import jax
import numpy as np

import jaxbiped as jb
from jaxbiped import distributed as dist
from jaxbiped.gait import transcription as tr
from jaxbiped.gait.optimize import WARM_RESOLVE, solver_options
from jaxbiped.model.params import PAPER_MASS_SETS
from jaxbiped.studies.sweep import PointTask, solve_point

from .specs import baseline_spec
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


def timed_point(task: PointTask) -> dict:
    """`solve_point`, with the worker's pid and the wall-clock start and end
    of the task (s since the epoch: comparable across local processes)."""
    t0 = time.time()
    out = solve_point(task)
    return dict(out, pid=os.getpid(), start=t0, end=time.time())


def _engine_run(name, executor, tasks, workers):
    """Warm-up (one task per worker), then every task, timed; see (d) above."""
    t0 = time.perf_counter()
    # distinct tasks: Dask runs identical ones (one key) once
    warm = dist.run_tasks(timed_point, tasks[:workers], executor=executor, progress=False)
    warmup_s = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as store:  # the point files are part of the cost
        start = time.time()
        run = dist.run_tasks(timed_point, tasks, executor=executor, store=store, progress=False)
        stop = time.time()
    rows = [r for r in run.results if r is not None]
    solve = sum(r["solve_seconds"] for r in rows)
    compile_s = sum(
        r["compile_seconds"] for r in rows
    )  # 0 after a warm-up that reached every worker
    last = {}
    for r in rows:
        last[r["pid"]] = max(last.get(r["pid"], start), r["end"])
    busy = sum(e - start for e in last.values())
    P = len(tasks)
    return dict(
        engine=name,
        workers=workers,
        worker_pids_in_warmup=len({r["pid"] for r in warm.results if r is not None}),
        worker_pids=len(last),
        points=P,
        errors=run.errors,
        statuses=[r["status"] if r is not None else "error" for r in run.results],
        cot=[r["cot"] if r is not None else None for r in run.results],
        iterations=[r["iterations"] if r is not None else None for r in run.results],
        warmup_seconds=warmup_s,
        wall_seconds=run.wall_seconds,
        points_per_second=P / run.wall_seconds,
        solve_seconds=solve,
        solve_seconds_per_point=solve / max(len(rows), 1),
        compile_seconds_in_run=compile_s,
        overhead_seconds_per_point=(busy - solve - compile_s) / P,
        overhead_fraction=(busy - solve - compile_s) / solve if solve > 0 else None,
        idle_tail_seconds_per_point=sum(stop - e for e in last.values()) / P,
    )


def run_engines(knots, points, workers=2):
    """(d): the P cold solves in one process, on `local_pool(workers)` and on a
    Dask LocalCluster of `workers` processes."""
    spec = baseline_spec(knots)
    masses = mass_grid(points)
    cont = jb.gait.Continuation()
    tasks = [PointTask(m, spec, cont) for m in masses]
    out = {"one process": _engine_run("one process", None, tasks, 1)}
    print("engines: one process done", flush=True)
    with dist.local_pool(workers) as pool:
        out["local pool"] = _engine_run(f"local_pool({workers})", pool, tasks, workers)
    print("engines: local pool done", flush=True)
    with dist.dask_executor(workers=workers) as ex:
        out["dask"] = _engine_run(f"Dask LocalCluster, {workers} workers", ex, tasks, workers)
    print("engines: dask done", flush=True)
    base = out["one process"]
    for r in out.values():
        r["speedup"] = base["wall_seconds"] / r["wall_seconds"]
        same = [a == b for a, b in zip(r["statuses"], base["statuses"], strict=True)]
        r["same_status_as_one_process"] = int(sum(same))
        d = [
            abs(a - b) / abs(b)
            for a, b in zip(r["cot"], base["cot"], strict=True)
            if a is not None and b is not None
        ]
        r["max_rel_cot_difference"] = max(d) if d else None
    return dict(
        knots=knots,
        points=points,
        workers=workers,
        start="cold (default guess, full continuation)",
        masses=masses.tolist(),
        engines=out,
        cores=len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
    )


def engines_table(res):
    rows = []
    for r in res["engines"].values():
        rows.append(
            (
                r["engine"],
                f"{sum(s == 'converged' for s in r['statuses'])}/{r['points']}",
                fmt(r["warmup_seconds"]),
                fmt(r["wall_seconds"]),
                fmt(r["points_per_second"]),
                fmt(r["speedup"]),
                fmt(r["solve_seconds_per_point"]),
                fmt(r["overhead_seconds_per_point"]),
                f"{100 * r['overhead_fraction']:.1f} %"
                if r["overhead_fraction"] is not None
                else "-",
                fmt(r["idle_tail_seconds_per_point"]),
            )
        )
    return (
        f"Engines: N = {res['knots']}, {res['points']} points, {res['start']}, "
        f"{res['workers']} workers.\n\n"
        + md_table(
            [
                "engine",
                "converged",
                "warm-up (s)",
                "wall (s)",
                "points/s",
                "vs one process",
                "solve per point (s)",
                "overhead per point (s)",
                "overhead / solve",
                "idle tail per point (s)",
            ],
            rows,
        )
    )


def run(knots, points, cold=False, warm_mu=None):
    spec = baseline_spec(knots)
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
    results["engines"] = run_engines(knots, points)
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
    engines = res["results"].get("engines")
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
        + ("" if engines is None else "\n\n" + engines_table(engines))
    )


def headline(res):
    r = res["results"]
    return (
        f"{res['points']} re-solves at N = {res['knots']}: vmapped batch "
        f"{fmt(r['batched']['solve_seconds'])} s, IPOPT loop {fmt(r['ipopt']['solve_seconds'])} s, "
        f"`optimize` loop {fmt(r['loop']['solve_seconds'])} s"
    )


def main(argv=None) -> int:
    """``python -m benchmarks.sweep_throughput --engines [--quick]``: (d) alone."""
    from . import metadata

    ap = argparse.ArgumentParser(prog="python -m benchmarks.sweep_throughput")
    ap.add_argument("--engines", action="store_true", required=True, help="run (d) alone")
    ap.add_argument("--quick", action="store_true", help="N = 20, 4 points")
    ap.add_argument("--out", type=Path, default=None, help="results file")
    a = ap.parse_args(argv)
    settings = {"knots": 20, "points": 4} if a.quick else {"knots": 60, "points": 32}
    if a.quick:  # as `python -m benchmarks --quick`: not results, a check that it runs
        jb.enable_compilation_cache()
    root = Path(__file__).resolve().parent / "results"
    out = a.out or (root / "quick" if a.quick else root) / "sweep_engines.json"
    t0 = time.perf_counter()
    res = run_engines(**settings)
    meta = metadata.collect(a.quick, settings)
    meta["command"] = " ".join(["python", "-m", "benchmarks.sweep_throughput", *sys.argv[1:]])
    meta["wall_seconds"] = time.perf_counter() - t0
    metadata.write_results(out, meta, res)
    print(engines_table(res))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    # through the package module, so that the workers unpickle `timed_point` by its name
    from benchmarks.sweep_throughput import main as _main

    raise SystemExit(_main())
