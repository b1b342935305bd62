"""The two implicit-differentiation solves of `jaxbiped.nlp` on the gait problem.

In one run, for paper set 5 at N knots: the Jacobian dz*/dm (z* the optimal
decision vector, m the five link masses) of a warm re-solve from the set-5
optimum, by `jax.jacfwd` through `minimize`, with

- `pinv`: the dense active-set pseudo-inverse (`SolverOptions(implicit_diff="pinv")`);
- `kkt`: the barrier KKT system through the structured block factorisation
  plus GMRES (`implicit_diff="kkt"`, the default with the structured solver);

and central differences of re-solves (step `--h` kg) as the reference.
Compile time (lower + compile of the jitted Jacobian, re-solve included) is
reported apart from the run time (median of `--repeat` calls). Writes
benchmarks/results/implicit_diff.json.

    python benchmarks/implicit_diff.py [--knots 60] [--repeat 3] [--h 1e-4]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxbiped  # noqa: F401
from jaxbiped import model
from jaxbiped.codesign.gradients import _solve
from jaxbiped.gait import GaitSpec, optimize
from jaxbiped.gait import transcription as tr
from jaxbiped.gait.optimize import solver_options
from jaxbiped.io import atomic_write_bytes, machine_info

RESULTS = Path(__file__).resolve().parent / "results"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--knots", type=int, default=60)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--h", type=float, default=1e-4)
    ap.add_argument("--warm-mu", type=float, default=1e-6)
    ap.add_argument("--out", type=Path, default=RESULTS / "implicit_diff.json")
    args = ap.parse_args(argv)

    spec = GaitSpec(knots=args.knots, exempt=max(2, args.knots // 12))
    sol = optimize(model.paper_params(5), spec)
    print(sol.message(), flush=True)
    if not sol.converged:
        raise SystemExit("the set-5 optimum did not converge; nothing to differentiate")
    z0, mult = tr.flatten(sol.trajectory), sol.result.multipliers
    m0 = jnp.asarray(model.PAPER_MASS_SETS[5], float)

    def xstar(opts):
        return lambda m: _solve(m, z0, mult, spec=spec, options=opts, warm_mu=args.warm_mu)[1].x

    rows, jac = {}, {}
    for method in ("kkt", "pinv"):
        f = jax.jit(jax.jacfwd(xstar(solver_options(spec, implicit_diff=method))))
        t0 = time.perf_counter()
        compiled = f.lower(m0).compile()
        compile_s = time.perf_counter() - t0
        times = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            J = jax.block_until_ready(compiled(m0))
            times.append(time.perf_counter() - t0)
        jac[method] = np.asarray(J)
        rows[method] = dict(compile_seconds=compile_s, run_seconds_median=statistics.median(times),
                            run_seconds=times, finite=bool(np.isfinite(J).all()))
        print(f"{method}: compile {compile_s:.1f} s, run {rows[method]['run_seconds_median']:.3f} s",
              flush=True)

    g = jax.jit(xstar(solver_options(spec)))
    fd = np.stack([(np.asarray(g(m0 + args.h * e)) - np.asarray(g(m0 - args.h * e))) / (2 * args.h)
                   for e in np.eye(5)], axis=1)
    scale = np.max(np.abs(fd), axis=0)
    for method, J in jac.items():
        rows[method]["relative_error_vs_fd_per_mass"] = (np.max(np.abs(J - fd), axis=0) / scale).tolist()
    a, b = jac["kkt"], jac["pinv"]
    res = {"benchmark": "implicit_diff", "date": time.strftime("%Y-%m-%d"), "knots": args.knots,
           "fd_step_kg": args.h, "warm_mu": args.warm_mu,
           "machine": machine_info(),
           "methods": rows,
           "kkt_vs_pinv_relative": float(np.max(np.abs(a - b)) / np.max(np.abs(b))),
           "speed_ratio_pinv_over_kkt": rows["pinv"]["run_seconds_median"] / rows["kkt"]["run_seconds_median"]}
    for method in jac:
        err = ", ".join(f"{e:.1e}" for e in rows[method]["relative_error_vs_fd_per_mass"])
        print(f"{method}: relative error vs FD per mass: {err}")
    print(f"kkt vs pinv: {res['kkt_vs_pinv_relative']:.1e}; pinv / kkt time "
          f"{res['speed_ratio_pinv_over_kkt']:.1f}x")
    atomic_write_bytes(args.out, (json.dumps(res, indent=2) + "\n").encode())
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
