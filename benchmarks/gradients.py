"""One gradient of COT* with respect to the five link masses: jaxbiped's
implicit differentiation against finite differences of IPOPT re-solves.

In one run, for paper set 5 at N knots (default 60, the paper's problem):

- jaxbiped, optimum from `jaxbiped.gait.optimize` (cold, continuation):
  - `envelope`: `codesign.optimal_cot_gradient`, the Lagrangian's partial
    derivative at the optimum (KKT multipliers; no re-solve, no linear solve);
  - `implicit`: `jax.jacfwd(codesign.optimal_cot)`: one warm re-solve at the
    same masses plus the implicit layer's KKT solve for dz*/dm (what
    `codesign` uses, since the closed loop needs dz*/dm too);
  - `fd_jaxbiped` (with `jaxbiped_fd=True`): central differences of 10 warm
    re-solves with jaxbiped's solver;
- IPOPT (`support/casadi_biped`, strong build, compiled C): central
  differences of 10 warm re-solves (primal and dual) from its own set-5
  optimum (`benchmarks/results/ipopt_solutions/set5.npz` at N = 60; solved
  here otherwise).

The two solvers sit at different local optima (docs/formulation.md), so their
gradients differ; each is checked against its own finite differences.
Times are medians of `repeat` runs after compilation (compile reported
separately).

    python -m benchmarks gradients
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxbiped  # noqa: F401  (float64)
from jaxbiped import model
from jaxbiped.codesign import optimal_cot, optimal_cot_gradient
from jaxbiped.gait import GaitSpec, optimize

from .tables import fmt, md_table

NAME = "gradients"
COMPARES = (
    "dCOT*/dm, the gradient of the optimal COT with respect to the five link masses at "
    "set 5: jaxbiped's envelope gradient (KKT multipliers) and implicit differentiation "
    "(warm re-solve plus one KKT solve) against central differences of 10 warm IPOPT "
    "strong re-solves; each solver checked against its own finite differences."
)
FULL = {"knots": 60, "repeat": 5, "h": 1e-3, "jaxbiped_fd": False}
QUICK = {"knots": 20, "repeat": 1, "h": 1e-3, "jaxbiped_fd": False}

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
    out = {
        "optimum": {
            "status": sol.status,
            "cot": sol.cot,
            "iterations": sol.iterations,
            "compile_s": sol.compile_seconds,
            "solve_s": sol.solve_seconds,
        }
    }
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
        "envelope": {
            "gradient": np.asarray(g_env).tolist(),
            "median_s": t_env,
            "compile_s": env_compile,
        },
        "implicit": {
            "gradient": np.asarray(g_imp).tolist(),
            "median_s": t_imp,
            "compile_s": imp_compile,
        },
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
            (f_plus, rp), (f_minus, rm) = f(m + e), f(m - e)
            ok &= bool(rp.converged) and bool(rm.converged)
            g[i] = (float(f_plus) - float(f_minus)) / (2 * h)
        return g, ok

    (g_fd, fd_ok), t_fd, _ = _timed(fd, repeat)
    out["fd_jaxbiped"] = {"gradient": g_fd.tolist(), "median_s": t_fd, "all_converged": fd_ok}
    return out


def _ipopt(N, repeat, h):
    from support.casadi_biped import gait as cg

    masses = np.asarray(model.PAPER_MASS_SETS[5], float)
    solver = cg.GaitSolver("strong", N=N)
    path = RESULTS / "ipopt_solutions" / "set5.npz"
    if N == 60 and path.exists():
        z = dict(np.load(path))
        x, lx, lg, source = (
            z["x"],
            z["lam_x"],
            z["lam_g"],
            str(path.relative_to(RESULTS.parent.parent)),
        )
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
    return {
        "source": source,
        "setup_s": solver.setup_s,
        "cot": float(r["f"]) / w_cot,
        "fd_ipopt": {
            "gradient": g.tolist(),
            "median_s": t_fd,
            "all_succeeded": ok,
            "iterations_per_resolve": iters,
        },
    }


def run(knots, repeat, h, jaxbiped_fd):
    t0 = time.time()
    jb = _jaxbiped(knots, repeat, h, jaxbiped_fd)
    ip = _ipopt(knots, repeat, h)
    t_ip = ip["fd_ipopt"]["median_s"]
    return {
        "knots": knots,
        "mass_set": 5,
        "h_kg": h,
        "repeat": repeat,
        "jaxbiped": jb,
        "ipopt": ip,
        "speedup_vs_ipopt_fd": {
            "envelope": t_ip / jb["envelope"]["median_s"],
            "implicit": t_ip / jb["implicit"]["median_s"],
        },
        "wall_s": time.time() - t0,
    }


def table(res):
    jb, ip = res["jaxbiped"], res["ipopt"]
    t_ip = ip["fd_ipopt"]["median_s"]
    rows = [
        ("jaxbiped envelope (multipliers)", jb["envelope"], jb["envelope"].get("compile_s")),
        ("jaxbiped implicit (re-solve + KKT)", jb["implicit"], jb["implicit"].get("compile_s")),
    ]
    if "fd_jaxbiped" in jb:
        rows.append(("jaxbiped FD, 10 warm re-solves", jb["fd_jaxbiped"], None))
    rows.append(("IPOPT FD, 10 warm re-solves", ip["fd_ipopt"], None))
    body = [
        (
            name,
            fmt(r["median_s"]),
            fmt(t_ip / r["median_s"]),
            "-" if c is None else fmt(c),
            " ".join(f"{v:+.5f}" for v in r["gradient"]),
        )
        for name, r, c in rows
    ]
    return (
        f"Paper set 5, N = {res['knots']}, FD step {fmt(res['h_kg'])} kg, medians of "
        f"{res['repeat']}. jaxbiped's optimum: COT {fmt(jb['optimum']['cot'], 4)}; IPOPT's: "
        f"{fmt(ip['cot'], 4)} (different local optima, so the gradients differ).\n\n"
        + md_table(
            ["method", "time (s)", "IPOPT FD / this", "compile (s)", "gradient (per kg)"], body
        )
    )


def headline(res):
    s = res["speedup_vs_ipopt_fd"]
    return (
        f"IPOPT finite differences / jaxbiped: envelope {fmt(s['envelope'])}x, "
        f"implicit {fmt(s['implicit'])}x"
    )
