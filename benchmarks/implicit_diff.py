"""The two implicit-differentiation solves of `jaxbiped.nlp` on the gait problem.

In one run, for paper set 5 at N knots: the Jacobian dz*/dm (z* the optimal
decision vector, m the five link masses) of a warm re-solve from the set-5
optimum, by `jax.jacfwd` through `minimize`, with

- `pinv`: the dense active-set pseudo-inverse (`SolverOptions(implicit_diff="pinv")`);
- `kkt`: the barrier KKT system through the structured block factorisation
  plus GMRES (`implicit_diff="kkt"`, the default with the structured solver);

and central differences of re-solves (step `--h` kg) as the reference.
Compile time (lower + compile of the jitted Jacobian, re-solve included) is
reported apart from the run time (median of `repeat` calls).

    python -m benchmarks implicit_diff
"""

from __future__ import annotations

import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxbiped  # noqa: F401
from jaxbiped import model
from jaxbiped.codesign.gradients import warm_solve
from jaxbiped.gait import GaitSpec, optimize
from jaxbiped.gait import transcription as tr
from jaxbiped.gait.optimize import solver_options

from .tables import fmt, md_table

NAME = "implicit_diff"
COMPARES = (
    "The two implicit-differentiation solves of `jaxbiped.nlp` on the gait problem: the "
    "Jacobian dz*/dm of set 5's optimal decision vector with respect to the five masses, "
    "through the barrier KKT system with the structured factorisation and GMRES (`kkt`, the "
    "default) against the dense active-set pseudo-inverse (`pinv`), both against central "
    "differences of re-solves."
)
FULL = {"knots": 60, "repeat": 3, "h": 1e-4, "warm_mu": 1e-6}
QUICK = {"knots": 20, "repeat": 1, "h": 1e-4, "warm_mu": 1e-6}


def run(knots, repeat, h, warm_mu):
    spec = GaitSpec(knots=knots, exempt=max(2, knots // 12))
    sol = optimize(model.paper_params(5), spec)
    print(sol.message(), flush=True)
    if not sol.converged:
        raise RuntimeError("the set-5 optimum did not converge; nothing to differentiate")
    z0, mult = tr.flatten(sol.trajectory), sol.result.multipliers
    m0 = jnp.asarray(model.PAPER_MASS_SETS[5], float)

    def xstar(opts):
        return lambda m: warm_solve(m, z0, mult, spec=spec, options=opts, warm_mu=warm_mu)[1].x

    rows, jac = {}, {}
    for method in ("kkt", "pinv"):
        f = jax.jit(jax.jacfwd(xstar(solver_options(spec, implicit_diff=method))))
        t0 = time.perf_counter()
        compiled = f.lower(m0).compile()
        compile_s = time.perf_counter() - t0
        times = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            J = jax.block_until_ready(compiled(m0))
            times.append(time.perf_counter() - t0)
        jac[method] = np.asarray(J)
        rows[method] = dict(
            compile_seconds=compile_s,
            run_seconds_median=statistics.median(times),
            run_seconds=times,
            finite=bool(np.isfinite(J).all()),
        )
        print(
            f"{method}: compile {compile_s:.1f} s, run {rows[method]['run_seconds_median']:.3f} s",
            flush=True,
        )

    g = jax.jit(xstar(solver_options(spec)))
    fd = np.stack(
        [(np.asarray(g(m0 + h * e)) - np.asarray(g(m0 - h * e))) / (2 * h) for e in np.eye(5)],
        axis=1,
    )
    scale = np.max(np.abs(fd), axis=0)
    for method, J in jac.items():
        rows[method]["relative_error_vs_fd_per_mass"] = (
            np.max(np.abs(J - fd), axis=0) / scale
        ).tolist()
    a, b = jac["kkt"], jac["pinv"]
    res = {
        "knots": knots,
        "fd_step_kg": h,
        "warm_mu": warm_mu,
        "methods": rows,
        "kkt_vs_pinv_relative": float(np.max(np.abs(a - b)) / np.max(np.abs(b))),
        "speed_ratio_pinv_over_kkt": rows["pinv"]["run_seconds_median"]
        / rows["kkt"]["run_seconds_median"],
    }
    for method in jac:
        err = ", ".join(f"{e:.1e}" for e in rows[method]["relative_error_vs_fd_per_mass"])
        print(f"{method}: relative error vs FD per mass: {err}")
    print(
        f"kkt vs pinv: {res['kkt_vs_pinv_relative']:.1e}; pinv / kkt time "
        f"{res['speed_ratio_pinv_over_kkt']:.1f}x"
    )
    return res


def table(res):
    rows = [
        (
            m,
            fmt(r["run_seconds_median"]),
            fmt(r["compile_seconds"]),
            ", ".join(fmt(e, 2) for e in r["relative_error_vs_fd_per_mass"]),
        )
        for m, r in res["methods"].items()
    ]
    return (
        f"Set 5, N = {res['knots']}, warm re-solve from barrier {fmt(res['warm_mu'])}, FD step "
        f"{fmt(res['fd_step_kg'])} kg.\n\n"
        + md_table(["method", "run (s)", "compile (s)", "relative error vs FD, per mass"], rows)
        + f"\n\n`pinv` / `kkt` run time: {fmt(res['speed_ratio_pinv_over_kkt'])}; the two "
        f"Jacobians differ by {fmt(res['kkt_vs_pinv_relative'], 2)} (relative)."
    )


def headline(res):
    return f"dz*/dm through the structured KKT system {fmt(res['speed_ratio_pinv_over_kkt'])}x faster than the dense pseudo-inverse"
