"""Which barrier should a warm re-solve start from? jaxbiped and IPOPT side by side.

A warm re-solve starts from a neighbouring optimum, primal and dual. The
barrier parameter it starts from decides how many iterations it spends
walking mu back down to the final barrier (1e-9 for both solvers at tol
1e-8). For each start barrier `mu0` in one run:

- **torso +0.5 kg** (the warm re-solve of `gait_vs_ipopt.py`): set 5 at
  N = 60, one stage (COT, eps^2 = 0.01) from each solver's own set-5
  optimum; jaxbiped with `Continuation(warm_mu=mu0, warm_push=1e-8)` and no
  fallback, IPOPT (CasADi strong: generated C, MUMPS) with its warm-start
  options and `mu_init=mu0` (`GaitSolver.solve(mu_init=)`; its set-5
  anchor's continuation keeps WARM_IPOPT's 1e-5 between stages). Iterations, median solve time over `--repeat`
  runs (after compilation), COT.
- **32-point sweep** (jaxbiped only; `sweep_throughput.py`'s mass grid,
  femur and tibia scaled in [0.8, 1.2]): a loop of `optimize` from the set-5
  optimum with `warm_mu=mu0` and `WARM_RESOLVE`'s fallbacks (1e-4, 1e-2).
  Statuses, iterations (sum, median, max: the max is what a vmapped batch
  waits for), solve time, and each point's COT against the `--reference`
  barrier's, since from a far start a smaller barrier can settle in another
  local optimum. `--ipopt-sweep` runs the same sweep with IPOPT (slow:
  about 10 minutes per barrier on a 2-core VM).

`--max-soc K` gives jaxbiped's re-solves `SolverOptions.max_soc = K`
(second-order corrections per line search; the anchor keeps the default).

Writes `benchmarks/results/warm_barrier.json` and prints a table.

    python benchmarks/warm_barrier.py [--mu 1e-5 1e-6 1e-7 1e-8 1e-9] [--repeat 5] [--ipopt-sweep]
                                      [--max-soc K] [--points P] [--out FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "benchmarks"))

import jaxbiped as jb  # noqa: E402
from jaxbiped import io  # noqa: E402
from jaxbiped.gait import transcription as tr  # noqa: E402
from jaxbiped.gait.optimize import WARM_RESOLVE, solver_options  # noqa: E402
from sweep_throughput import mass_grid  # noqa: E402

RESULTS = ROOT / "benchmarks" / "results"
TORSO = np.array([0, 0, 0, 0, 0.5])


def jaxbiped_torso(anchor, spec, mu0, repeat, options=None):
    heavier = jb.from_masses(np.asarray(anchor.params.masses) + TORSO)
    cont = dataclasses.replace(WARM_RESOLVE, warm_mu=mu0, fallback_warm_mu=())
    runs = [jb.optimize(heavier, spec, init=anchor, continuation=cont, options=options)
            for _ in range(repeat)]
    return dict(status=runs[0].status, iterations=runs[0].iterations, cot=runs[0].cot,
                solve_seconds_median=statistics.median(r.solve_seconds for r in runs),
                solve_seconds=[r.solve_seconds for r in runs])


def ipopt_torso(cg, solver, sol, mu0, repeat):
    """`sol`: IPOPT's set-5 optimum (`mu0` changes only the re-solve, not it)."""
    runs = [solver.solve(sol.masses + TORSO, stages=cg.DEFAULT_STAGES[-1:], x0=sol.x,
                         lam_x0=sol.lam_x, lam_g0=sol.lam_g, refine=0, mu_init=mu0)
            for _ in range(repeat)]
    return dict(status="converged" if runs[0].success else "failed", iterations=int(runs[0].iters),
                cot=float(runs[0].cot_reg), anchor_cot=float(sol.cot_reg),
                solve_seconds_median=statistics.median(r.solve_time for r in runs),
                solve_seconds=[r.solve_time for r in runs])


def jaxbiped_sweep(anchor, spec, masses, mu0, options=None):
    cont = dataclasses.replace(WARM_RESOLVE, warm_mu=mu0)
    sols = [jb.optimize(jb.from_masses(m), spec, init=anchor, continuation=cont, options=options)
            for m in masses]
    it = [s.iterations for s in sols]
    return dict(statuses=[s.status for s in sols], converged=sum(s.converged for s in sols),
                iterations=it, iterations_sum=int(sum(it)), iterations_median=float(np.median(it)),
                iterations_max=int(max(it)), fallback_used=sum(len(s.stages) > 1 for s in sols),
                cot=[s.cot for s in sols], solve_seconds=float(sum(s.solve_seconds for s in sols)))


def ipopt_sweep(cg, solver, anchor, masses, mu0):
    sols = [solver.solve(m, stages=(cg.DEFAULT_STAGES[-1],), x0=anchor.x, lam_x0=anchor.lam_x,
                         lam_g0=anchor.lam_g, mu_init=mu0) for m in masses]
    it = [int(s.iters) for s in sols]
    return dict(converged=int(sum(s.success for s in sols)), iterations=it,
                iterations_sum=int(sum(it)), cot=[float(s.cot_reg) for s in sols],
                solve_seconds=float(sum(s.solve_time for s in sols)))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mu", type=float, nargs="+", default=[1e-5, 1e-6, 1e-7, 1e-8, 1e-9])
    ap.add_argument("--reference", type=float, default=1e-6,
                    help="barrier whose sweep COTs the others are compared with (default 1e-6)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--points", type=int, default=32)
    ap.add_argument("--ipopt-sweep", action="store_true", help="also run the sweep with IPOPT (slow)")
    ap.add_argument("--max-soc", type=int, default=None,
                    help="SolverOptions.max_soc of jaxbiped's re-solves (default: the solver's)")
    ap.add_argument("--out", type=Path, default=RESULTS / "warm_barrier.json")
    args = ap.parse_args(argv)
    for name in ("repeat", "points"):
        if getattr(args, name) < 1:
            raise SystemExit(f"--{name} must be >= 1")
    if any(not (0 < m < 1) for m in args.mu):
        raise SystemExit("--mu values must lie in (0, 1)")
    if args.max_soc is not None and args.max_soc < 0:
        raise SystemExit("--max-soc must be >= 0")
    mus = sorted(set(args.mu) | {args.reference}, reverse=True)
    from casadi_biped import gait as cg

    spec = jb.GaitSpec()
    p5 = jb.paper_params(5)
    w0 = np.asarray(tr.flatten(jb.default_guess(p5, spec)))
    anchor = jb.optimize(p5, spec)
    options = None if args.max_soc is None else solver_options(spec, max_soc=args.max_soc)
    print(f"jaxbiped set-5 anchor: {anchor.message()}", flush=True)
    solver = cg.GaitSolver("strong", N=spec.knots)
    ipopt_anchor = solver.solve(np.asarray(p5.masses), w0=w0)
    masses = mass_grid(args.points)
    rows = []
    for mu0 in mus:
        row = dict(mu0=mu0,
                   torso=dict(jaxbiped=jaxbiped_torso(anchor, spec, mu0, args.repeat, options),
                              ipopt=ipopt_torso(cg, solver, ipopt_anchor, mu0, args.repeat)),
                   sweep=dict(jaxbiped=jaxbiped_sweep(anchor, spec, masses, mu0, options)))
        if args.ipopt_sweep:
            row["sweep"]["ipopt"] = ipopt_sweep(cg, solver, ipopt_anchor, masses, mu0)
        rows.append(row)
        t, s = row["torso"], row["sweep"]["jaxbiped"]
        print(f"mu0 {mu0:.0e}: torso ours {t['jaxbiped']['iterations']} it "
              f"{t['jaxbiped']['solve_seconds_median']:.3f} s, IPOPT {t['ipopt']['iterations']} it "
              f"{t['ipopt']['solve_seconds_median']:.3f} s; sweep {s['converged']}/{len(masses)} "
              f"converged, {s['iterations_sum']} it (max {s['iterations_max']}), "
              f"{s['solve_seconds']:.1f} s", flush=True)
    ref = np.asarray(next(r for r in rows if r["mu0"] == args.reference)["sweep"]["jaxbiped"]["cot"])
    for r in rows:
        s = r["sweep"]["jaxbiped"]
        d = np.asarray(s["cot"]) - ref
        s["vs_reference"] = dict(reference_mu0=args.reference, cot_mean=float(np.mean(s["cot"])),
                                 lower=int((d < -1e-8).sum()), higher=int((d > 1e-8).sum()),
                                 max_abs_difference=float(np.abs(d).max()))
    report = dict(spec=spec.options_summary(), points=len(masses),
                  max_soc=jb.SolverOptions().max_soc if args.max_soc is None else args.max_soc,
                  rows=rows, machine=io.machine_info(), versions=io.package_versions(),
                  date=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    io.atomic_write_json(args.out, report)
    print(f"\n{'mu0':>6} | {'torso +0.5 kg: ours':>22} | {'IPOPT':>16} | sweep of {len(masses)} (ours): "
          f"conv, iterations sum/median/max, solve s, COT vs mu0={args.reference:.0e} lower/higher")
    for r in rows:
        t, s = r["torso"], r["sweep"]["jaxbiped"]
        v = s["vs_reference"]
        print(f"{r['mu0']:>6.0e} | {t['jaxbiped']['iterations']:>3} it {t['jaxbiped']['solve_seconds_median']:>7.3f} s"
              f"      | {t['ipopt']['iterations']:>3} it {t['ipopt']['solve_seconds_median']:>7.3f} s | "
              f"{s['converged']}/{len(masses)}, {s['iterations_sum']}/{s['iterations_median']:.0f}/"
              f"{s['iterations_max']}, {s['solve_seconds']:.1f} s, {v['lower']}/{v['higher']}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
