"""One gradient of COT* with respect to the five link masses: jaxbiped's
implicit differentiation against finite differences of IPOPT re-solves.

In one run, for paper set 5 at N knots (default 60, the paper's problem):

- jaxbiped, optimum from `jaxbiped.gait.optimize` (cold, continuation):
  - `envelope`: `codesign.optimal_cot_gradient`, the Lagrangian's partial
    derivative at the optimum (KKT multipliers; no re-solve, no linear solve);
  - `implicit`: `jax.jacfwd(codesign.optimal_cot)`: one warm re-solve at the
    same masses plus the implicit layer's KKT solve for dz*/dm (what
    `codesign` uses, since the closed loop needs dz*/dm too);
  - `fd_jaxbiped` (with `--jaxbiped-fd`): central differences of 10 warm
    re-solves with jaxbiped's solver;
- IPOPT (`benchmarks/casadi_biped`, strong build, compiled C): central
  differences of 10 warm re-solves (primal and dual) from its own set-5
  optimum (`benchmarks/results/ipopt_solutions/set5.npz` at N = 60; solved
  here otherwise).

The two solvers sit at different local optima (FORMULATION.md), so their
gradients differ; each is checked against its own finite differences.
Times are medians of `--repeat` runs after compilation (compile reported
separately). Writes benchmarks/results/gradients.json and prints a table.

    python benchmarks/gradients.py [--knots 60] [--repeat 5] [--h 1e-3] [--jaxbiped-fd]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402

import jaxbiped  # noqa: E402,F401
from jaxbiped.io import machine_info  # noqa: E402
from jaxbiped import model  # noqa: E402
from jaxbiped.codesign import optimal_cot, optimal_cot_gradient  # noqa: E402
from jaxbiped.gait import GaitSpec, optimize  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"


def _timed(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return out, statistics.median(times), times


def _jaxbiped(N, repeat, h, with_fd):
    masses = np.asarray(model.PAPER_MASS_SETS[5], float)
    exempt = 5 if N >= 60 else max(1, round(5 * N / 60))
    spec = GaitSpec(knots=N, exempt=exempt)
    sol = optimize(model.from_masses(masses), spec)
    out = {"optimum": {"status": sol.status, "cot": sol.cot, "iterations": sol.iterations,
                       "compile_s": sol.compile_seconds, "solve_s": sol.solve_seconds}}
    m = jnp.asarray(masses)

    t0 = time.perf_counter()
    jax.block_until_ready(optimal_cot_gradient(sol))
    env_compile = time.perf_counter() - t0
    g_env, t_env, _ = _timed(lambda: optimal_cot_gradient(sol), repeat)

    jac = jax.jit(jax.jacfwd(lambda mm: optimal_cot(mm, sol)[0]))
    t0 = time.perf_counter()
    jax.block_until_ready(jac(m))
    imp_compile = time.perf_counter() - t0
    g_imp, t_imp, _ = _timed(lambda: jac(m), repeat)

    out |= {
        "envelope": {"gradient": np.asarray(g_env).tolist(), "median_s": t_env, "compile_s": env_compile},
        "implicit": {"gradient": np.asarray(g_imp).tolist(), "median_s": t_imp, "compile_s": imp_compile},
    }
    if not with_fd:
        return out
    f = jax.jit(lambda mm: optimal_cot(mm, sol))
    jax.block_until_ready(f(m))  # compile

    def fd():
        g, ok = np.zeros(5), True
        for i in range(5):
            e = np.zeros(5)
            e[i] = h
            (vp, rp), (vm, rm) = f(m + e), f(m - e)
            ok &= bool(rp.converged) and bool(rm.converged)
            g[i] = (float(vp) - float(vm)) / (2 * h)
        return g, ok

    (g_fd, fd_ok), t_fd, _ = _timed(fd, repeat)
    out["fd_jaxbiped"] = {"gradient": g_fd.tolist(), "median_s": t_fd, "all_converged": fd_ok}
    return out


def _ipopt(N, repeat, h):
    from casadi_biped import gait as cg

    masses = np.asarray(model.PAPER_MASS_SETS[5], float)
    solver = cg.GaitSolver("strong", N=N)
    path = RESULTS / "ipopt_solutions" / "set5.npz"
    if N == 60 and path.exists():
        z = dict(np.load(path))
        x, lx, lg, source = z["x"], z["lam_x"], z["lam_g"], str(path.relative_to(RESULTS.parent.parent))
    else:
        sol = solver.solve(masses)
        x, lx, lg, source = sol.x, sol.lam_x, sol.lam_g, "solved in this run"
    # one warm re-solve at the optimum's own masses first: a converged starting point
    r, st, _ = solver.solve_stage(x, masses, 0.01, *cg.DEFAULT_STAGES[-1][2:], lam_x0=lx, lam_g0=lg)
    x, lx, lg = (np.array(r[a]).ravel() for a in ("x", "lam_x", "lam_g"))
    w_cot, w_u2 = cg.DEFAULT_STAGES[-1][2:]

    def fd():
        g, ok, iters = np.zeros(5), True, []
        for i in range(5):
            vals = []
            for s in (1, -1):
                mm = masses.copy()
                mm[i] += s * h
                r, st, _ = solver.solve_stage(x, mm, 0.01, w_cot, w_u2, lam_x0=lx, lam_g0=lg)
                ok &= st["return_status"] == "Solve_Succeeded"
                iters.append(int(st["iter_count"]))
                vals.append(float(r["f"]) / w_cot)  # the objective is w_cot * COT
            g[i] = (vals[0] - vals[1]) / (2 * h)
        return g, ok, iters

    (g, ok, iters), t_fd, _ = _timed(fd, repeat)
    return {"source": source, "setup_s": solver.setup_s, "cot": float(r["f"]) / w_cot,
            "fd_ipopt": {"gradient": g.tolist(), "median_s": t_fd, "all_succeeded": ok,
                         "iterations_per_resolve": iters}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--knots", type=int, default=60)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--h", type=float, default=1e-3, help="finite-difference step (kg)")
    ap.add_argument("--out", type=Path, default=RESULTS / "gradients.json")
    ap.add_argument("--jaxbiped-fd", action="store_true",
                    help="also time central differences of jaxbiped re-solves (one more compile)")
    args = ap.parse_args(argv)
    t0 = time.time()
    jb = _jaxbiped(args.knots, args.repeat, args.h, args.jaxbiped_fd)
    ip = _ipopt(args.knots, args.repeat, args.h)
    t_ip = ip["fd_ipopt"]["median_s"]
    res = {"knots": args.knots, "mass_set": 5, "h_kg": args.h, "repeat": args.repeat,
           "jaxbiped": jb, "ipopt": ip,
           "speedup_vs_ipopt_fd": {"envelope": t_ip / jb["envelope"]["median_s"],
                                   "implicit": t_ip / jb["implicit"]["median_s"]},
           "machine": machine_info(),
           "date": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), "wall_s": time.time() - t0}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=2))
    print(f"dCOT*/dm, paper set 5, N = {args.knots}, median of {args.repeat} (s; compile apart)")
    print(f"{'method':<34}{'time (s)':>10}{'vs IPOPT FD':>13}  gradient (per kg)")
    rows = [("jaxbiped envelope (multipliers)", jb["envelope"]),
            ("jaxbiped implicit (re-solve+KKT)", jb["implicit"]),
            ("IPOPT FD, 10 warm re-solves", ip["fd_ipopt"])]
    if "fd_jaxbiped" in jb:
        rows.insert(2, ("jaxbiped FD, 10 warm re-solves", jb["fd_jaxbiped"]))
    for name, r in rows:
        g = " ".join(f"{v:+.5f}" for v in r["gradient"])
        print(f"{name:<34}{r['median_s']:>10.4f}{t_ip / r['median_s']:>12.1f}x  {g}")
    print(f"compile: envelope {jb['envelope']['compile_s']:.1f} s, implicit "
          f"{jb['implicit']['compile_s']:.1f} s; wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
