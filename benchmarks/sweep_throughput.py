"""Sweep throughput: P mass distributions around set 5, solved four ways in one run.

(a) `jaxbiped.sweep_gaits`: one batched (vmapped) solve for all points;
(a') `jaxbiped.sweep_gaits(chunk=device count)`: one point per device at a
    time, each device running the unbatched solve (on a CPU host: one point
    after another), still resumable;
(b) a Python loop of `jaxbiped.optimize`, one point at a time;
(c) a Python loop of IPOPT solves (the strong CasADi baseline of
    `benchmarks/casadi_biped`: mapped SX, generated C, MUMPS) on the same
    formulation.

Every point is warm-started (primal and dual) from each solver's own set-5
optimum and solves the final stage (COT, eps^2 = 0.01), as a sweep around a
solved design does (jaxbiped: barrier 1e-8, bound push 1e-8, falling back
to 1e-4 then 1e-2, `WARM_RESOLVE`; IPOPT: its warm-start options, mu_init
1e-8 (`RESOLVE_MU_INIT`), pushes 1e-8; `--warm-mu` sets the first barrier
of both); with `--cold` every point starts from the default guess
with the full continuation instead. Masses: femur and tibia each scaled by
a factor in [0.8, 1.2] (a deterministic grid), the torso takes the rest of
70 kg. Compile/setup time is reported separately from solve time; solves
per second count solve time only and, separately, wall time including
compilation; each point's iteration count is kept for (a), (a') and (b).
Writes `benchmarks/results/sweep_throughput.json` and prints a
table.

    python benchmarks/sweep_throughput.py [--knots 60] [--points 32] [--cold] [--warm-mu 1e-8]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import jax  # noqa: E402

import jaxbiped as jb  # noqa: E402
from jaxbiped import io  # noqa: E402
from jaxbiped.gait import transcription as tr  # noqa: E402
from jaxbiped.gait.optimize import WARM_RESOLVE, solver_options  # noqa: E402
from jaxbiped.model.params import PAPER_MASS_SETS  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"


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
    return dict(method=name, points=len(statuses), converged=int(sum(conv)), statuses=list(statuses),
                **extra,
                cot=[float(c) for c in cots], solve_seconds=solve_s, compile_seconds=compile_s,
                wall_seconds=wall_s, solves_per_second=len(statuses) / solve_s if solve_s > 0 else None,
                solves_per_second_with_compile=len(statuses) / wall_s if wall_s > 0 else None)


def resolve_continuation(warm_mu=None):
    """`WARM_RESOLVE`, with its first barrier replaced by `warm_mu` if given."""
    return WARM_RESOLVE if warm_mu is None else dataclasses.replace(WARM_RESOLVE, warm_mu=warm_mu)


def run_batched(masses, spec, anchor, cold, chunk=None, options=None, warm_mu=None):
    t0 = time.perf_counter()
    # warm: the same start settings as the loop's `optimize(init=anchor)` (WARM_RESOLVE)
    sw = jb.sweep_gaits(masses, spec, init=None if cold else anchor, progress=False,
                        continuation=None if cold else resolve_continuation(warm_mu), chunk=chunk,
                        options=options)
    wall = time.perf_counter() - t0
    name = ("jaxbiped sweep_gaits (vmap)" if chunk is None else
            f"jaxbiped sweep_gaits, chunk={chunk} (one point per device, unbatched)")
    out = _summary(name, sw.status, sw.cot, sw.wall_seconds, sw.compile_seconds, wall, sw.iterations)
    out["attempts"] = sw.attempts.tolist()  # runs of the schedule per point (1: no fallback)
    return out, sw


def run_loop(masses, spec, anchor, cold, options=None, warm_mu=None):
    t0 = time.perf_counter()
    statuses, cots, iters, solve = [], [], [], 0.0
    compile_s = 0.0
    for m in masses:
        # warm: one stage from the anchor's primal and dual (optimize's default for a GaitSolution init)
        sol = jb.optimize(jb.from_masses(m), spec, init=None if cold else anchor, options=options,
                          continuation=None if cold else resolve_continuation(warm_mu))
        statuses.append(sol.status)
        cots.append(sol.cot)
        iters.append(sol.iterations)
        solve += sol.solve_seconds
        compile_s += sol.compile_seconds if np.isfinite(sol.compile_seconds) else 0.0
    wall = time.perf_counter() - t0
    return _summary("jaxbiped optimize, Python loop", statuses, cots, solve, compile_s, wall, iters)


def run_ipopt(masses, spec, cold, warm_mu=None):
    from benchmarks.casadi_biped import gait as cg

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
            sol = solver.solve(m, stages=(cg.DEFAULT_STAGES[-1],), x0=anchor.x, lam_x0=anchor.lam_x,
                               lam_g0=anchor.lam_g,
                               mu_init=cg.RESOLVE_MU_INIT if warm_mu is None else warm_mu)
        statuses.append("converged" if sol.success else sol.stages[-1].status)
        cots.append(sol.cot_reg)
        solve += sol.solve_time
    wall = time.perf_counter() - t0 - anchor_s
    out = _summary("IPOPT (CasADi strong, C + MUMPS), Python loop", statuses, cots, solve, setup, wall)
    out["anchor"] = dict(status="converged" if anchor.success else "failed", cot=float(anchor.cot_reg),
                         seconds=anchor_s)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--knots", type=int, default=60, help="intervals N (default 60)")
    ap.add_argument("--points", type=int, default=32, help="mass distributions (default 32)")
    ap.add_argument("--cold", action="store_true", help="default guess + continuation for every point")
    ap.add_argument("--krylov", type=int, default=None, metavar="K",
                    help="GMRES steps of jaxbiped's KKT solve in the sweep (default: the gait "
                         "solver's, 20; 0: plain iterative refinement)")
    ap.add_argument("--skip", nargs="*", default=(), choices=("batched", "chunked", "loop", "ipopt"))
    ap.add_argument("--out", type=Path, default=RESULTS / "sweep_throughput.json")
    ap.add_argument("--warm-mu", type=float, default=None, metavar="MU",
                    help="first barrier of every warm re-solve, jaxbiped's and IPOPT's (default: "
                         "WARM_RESOLVE's and RESOLVE_MU_INIT's, 1e-8)")
    args = ap.parse_args(argv)
    if args.points < 1:
        raise SystemExit("--points must be >= 1")
    if args.warm_mu is not None and not 0 < args.warm_mu < 1:
        raise SystemExit("--warm-mu must lie in (0, 1)")
    spec = jb.GaitSpec(knots=args.knots, exempt=5)  # the CasADi baseline exempts 5 knots at each end
    masses = mass_grid(args.points)

    # the anchor is always solved with the default options, so --krylov
    # changes only the sweep's solves
    opts = solver_options(spec, krylov_steps=args.krylov)
    results = {}
    anchor = None
    if not args.cold or {"loop", "batched", "chunked"} - set(args.skip):
        t0 = time.perf_counter()
        anchor = jb.optimize(jb.paper_params(5), spec)
        results["jaxbiped_anchor"] = dict(status=anchor.status, cot=anchor.cot, seconds=time.perf_counter() - t0,
                                          compile_seconds=anchor.compile_seconds)
        print(f"jaxbiped set-5 anchor: {anchor.message()} ({results['jaxbiped_anchor']['seconds']:.0f} s "
              f"incl. compile)", flush=True)
    if "batched" not in args.skip:
        results["batched"], _ = run_batched(masses, spec, anchor, args.cold, options=opts,
                                            warm_mu=args.warm_mu)
        print("batched done", flush=True)
    if "chunked" not in args.skip:
        # one point per device at a time: no lockstep with the slowest point
        results["chunked"], _ = run_batched(masses, spec, anchor, args.cold,
                                            chunk=len(jax.devices()), options=opts, warm_mu=args.warm_mu)
        print("chunked done", flush=True)
    if "loop" not in args.skip:
        results["loop"] = run_loop(masses, spec, anchor, args.cold, options=opts, warm_mu=args.warm_mu)
        print("loop done", flush=True)
    if "ipopt" not in args.skip:
        results["ipopt"] = run_ipopt(masses, spec, args.cold, warm_mu=args.warm_mu)
        print("ipopt done", flush=True)

    report = dict(knots=args.knots, points=args.points, kkt_solver=repr(opts.kkt_solver),
                  warm_mu=resolve_continuation(args.warm_mu).warm_mu,
                  start="cold" if args.cold else "warm from set-5 optimum",
                  masses=masses.tolist(), results=results,
                  machine=io.machine_info(),
                  versions=io.package_versions(),
                  date=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    io.atomic_write_json(args.out, report)
    print(f"\nN = {args.knots}, {args.points} points, {report['start']}; devices {report['machine']['devices']}")
    print(f"{'method':<48} {'conv':>6} {'solve s':>9} {'compile s':>10} {'wall s':>8} {'solves/s':>9} "
          f"{'incl. compile':>13}")
    for key in ("batched", "chunked", "loop", "ipopt"):
        r = results.get(key)
        if r is None:
            continue
        print(f"{r['method']:<48} {r['converged']:>3}/{r['points']:<2} {r['solve_seconds']:>9.2f} "
              f"{r['compile_seconds']:>10.2f} {r['wall_seconds']:>8.2f} {r['solves_per_second']:>9.3f} "
              f"{r['solves_per_second_with_compile']:>13.3f}")
        if "iterations" in r:
            it = np.asarray(r["iterations"])
            print(f"{'':<48} iterations per point: median {np.median(it):.0f}, max {it.max()}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
