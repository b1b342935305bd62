"""Where the time of one interior-point iteration goes, jaxbiped beside IPOPT.

The gait problem (paper set 5, N = 60) at jaxbiped's own set-5 optimum,
solved first (the pieces are timed at that point):

- jaxbiped: each piece of an iteration jitted alone and timed after
  compilation (median of `--repeat` calls): the constraints c, the colored
  Jacobian and the colored Hessian of the Lagrangian (their seeds all vmapped
  and batched as the gait solver does, `StructuredDerivatives.jvp_batch` /
  `hvp_batch`), the block factorisation and the solve (the default GMRES
  preconditioned by the condensed factor, the plain iterative refinement,
  and the cyclic chain elimination); then a whole warm re-solve (torso
  +0.5 kg) per iteration, with the solver's options, with all seeds
  vmapped, with the cyclic elimination and with the plain refinement.
- IPOPT strong (`support.casadi_biped.gait.GaitSolver("strong")`, generated C code,
  MUMPS): the same warm re-solve; per-call times of its functions from the
  solver's own statistics (`t_wall_nlp_*` / `n_call_nlp_*`), and the
  remainder (linear algebra and IPOPT's own work) per iteration.

The pieces are jaxbiped's internals (`jaxbiped.gait.optimize`'s problem
builders), so this benchmark follows their names.

    python -m benchmarks iteration_cost
"""

from __future__ import annotations

import dataclasses
import importlib
import statistics

import jax
import jax.numpy as jnp
import numpy as np

import jaxbiped as jb
from jaxbiped.gait import transcription as tr

from .kkt_scaling import timeit
from .specs import baseline_spec, solver_functions
from .tables import fmt, md_table

_opt = importlib.import_module("jaxbiped.gait.optimize")

NAME = "iteration_cost"
COMPARES = (
    "One interior-point iteration on the walking NLP (set 5, N = 60), piece by piece "
    "(constraints, colored Jacobian and Hessian, block factorisation, GMRES or plain "
    "refined solve, cyclic elimination) and as whole warm re-solves per iteration, against "
    "IPOPT strong's per-call statistics (`t_wall_nlp_*` / `n_call_nlp_*`) on the same warm "
    "re-solve."
)
FULL = {"repeat": 20, "knots": 60}
QUICK = {"repeat": 3, "knots": 20}


def _jaxbiped(repeat, knots):
    spec, params = baseline_spec(knots), jb.paper_params(5)
    base = _opt.optimize(params, spec)
    traj = base.trajectory
    opts = _opt.solver_options(spec)
    D, K = opts.derivatives, opts.kkt_solver
    S, z, c, lag = solver_functions(spec, params, traj)

    rows = {}

    def put(name, fn, *args):
        """Time jax.jit(fn)(*args); return the jitted fn (compiled: calling it again is free)."""
        f = jax.jit(fn)
        run_s, cs = timeit(f, *args, reps=repeat)
        rows[name] = {"compile_seconds": cs, "run_ms": 1e3 * run_s}
        print(f"  jaxbiped {name:28s} {1e3 * run_s:8.3f} ms   (compile {cs:5.1f} s)", flush=True)
        return f

    put("constraints c", c, z)

    def jacobian_with(jb_):
        D2 = dataclasses.replace(D, jvp_batch=jb_)
        return lambda z: D2.jacobian(c, z)

    def hessian_with(hb):
        D2 = dataclasses.replace(D, hvp_batch=hb)
        return lambda z: D2.hessian(lag, z)

    jac = {
        jb_: put(f"jacobian (jvp_batch={jb_})", jacobian_with(jb_), z)
        for jb_ in (None, D.jvp_batch)
    }
    J = jac[D.jvp_batch](z)
    hess = {hb: put(f"hessian (hvp_batch={hb})", hessian_with(hb), z) for hb in (None, D.hvp_batch)}
    H = hess[D.hvp_batch](z)
    sigma = jnp.ones(S.n + S.m_in)
    # delta_c as at the end of a solve (1e-8 mu^(1/4), mu = 1e-9), where the
    # GMRES preconditioner differs from the system solved
    dc = opts.delta_c_base * 1e-9**opts.kappa_c
    fac, _ = put("factor", lambda H, J: K.factor(H, J, sigma, 1e-4, dc), H, J)(H, J)
    r_x, r_c = jnp.ones(S.n + S.m_in), jnp.ones(S.m)
    put(
        f"solve (GMRES, <= {K.krylov_steps} steps, to {K.krylov_tol:g})",
        lambda fac: K.solve(fac, r_x, r_c),
        fac,
    )
    Kp = dataclasses.replace(K, krylov_steps=0)
    fac_p, _ = jax.jit(lambda H, J: Kp.factor(H, J, sigma, 1e-4, dc))(H, J)
    put("solve (plain refinement: 1-3 steps, to 1e-12)", lambda fac: Kp.solve(fac, r_x, r_c), fac_p)
    Kc = dataclasses.replace(K, elimination="cyclic")
    fac_c, _ = put("factor (cyclic)", lambda H, J: Kc.factor(H, J, sigma, 1e-4, dc), H, J)(H, J)
    put("solve (cyclic, GMRES)", lambda fac: Kc.solve(fac, r_x, r_c), fac_c)

    # the whole warm re-solve, with the solver's seed batching and with all
    # seeds vmapped, alternating so that both see the same machine
    heavier = jb.from_masses(np.asarray(params.masses) + np.array([0, 0, 0, 0, 0.5]))
    variants = {
        f"jvp_batch={D.jvp_batch}, hvp_batch={D.hvp_batch}": opts,
        "jvp_batch=None, hvp_batch=None": dataclasses.replace(
            opts, derivatives=dataclasses.replace(D, hvp_batch=None, jvp_batch=None)
        ),
        "elimination=cyclic": dataclasses.replace(opts, kkt_solver=Kc),
        "krylov_steps=0 (plain refinement)": dataclasses.replace(opts, kkt_solver=Kp),
    }
    runs = {name: [] for name in variants}
    for _ in range(max(3, repeat // 4)):
        for name, o in variants.items():
            runs[name].append(_opt.optimize(heavier, spec, init=base, options=o))
    warm = {}
    for name, ws in runs.items():
        it = ws[0].iterations
        sec = statistics.median(s.solve_seconds for s in ws)
        warm[name] = {
            "status": ws[0].status,
            "iterations": it,
            "solve_seconds_median": sec,
            "ms_per_iteration": 1e3 * statistics.median(s.solve_seconds / s.iterations for s in ws),
            # the default variant was compiled by the base solve
            "compile_seconds": ws[0].compile_seconds
            if ws[0].compile_seconds > 0
            else base.compile_seconds,
        }
        print(
            f"  jaxbiped warm re-solve, {name}: {it} iterations, {sec:.3f} s, "
            f"{warm[name]['ms_per_iteration']:.1f} ms/iteration "
            f"(compile {warm[name]['compile_seconds']:.1f} s)",
            flush=True,
        )
    default = warm[next(iter(variants))]
    return {
        "pieces": rows,
        "warm_resolve": default,
        "warm_resolve_variants": warm,
        "default_jvp_batch": D.jvp_batch,
        "default_hvp_batch": D.hvp_batch,
        "base_cot": base.cot,
        "base_iterations": base.iterations,
    }


def _ipopt(repeat, knots):
    from support.casadi_biped import gait as cg

    p = jb.paper_params(5)
    solver = cg.GaitSolver("strong", N=knots)
    masses = np.asarray(p.masses)
    w0 = np.asarray(tr.flatten(jb.default_guess(p, baseline_spec(knots))))
    sol = solver.solve(masses, w0=w0)
    heavier = masses + np.array([0, 0, 0, 0, 0.5])
    runs = []
    for _ in range(max(3, repeat // 4)):
        x0 = solver.to_x(sol.w, 0.01)
        r, st, dt = solver.solve_stage(x0, heavier, 0.01, 1000.0, 0.0, sol.lam_x, sol.lam_g)
        runs.append((dt, st))
    dt, st = sorted(runs, key=lambda r: r[0])[len(runs) // 2]
    it = int(st["iter_count"])
    fns = {}
    spent = 0.0
    for key in sorted(st):
        if key.startswith("n_call_nlp_") and st[key]:
            name = key[len("n_call_") :]
            t = float(st.get("t_wall_" + name, 0.0))
            spent += t
            fns[name] = {"calls": int(st[key]), "ms_per_call": 1e3 * t / st[key]}
            print(f"  IPOPT    {name:28s} {1e3 * t / st[key]:8.3f} ms/call ({st[key]} calls)")
    rest = (dt - spent) / max(it, 1)
    print(
        f"  IPOPT    warm re-solve: {it} iterations, {dt:.3f} s, {1e3 * dt / it:.1f} ms/iteration "
        f"(functions {1e3 * spent / it:.1f}, the rest {1e3 * rest:.1f})"
    )
    return {
        "status": st["return_status"],
        "iterations": it,
        "solve_seconds_median": dt,
        "ms_per_iteration": 1e3 * dt / it,
        "functions": fns,
        "functions_ms_per_iteration": 1e3 * spent / it,
        "linear_algebra_and_rest_ms_per_iteration": 1e3 * rest,
    }


def run(repeat, knots):
    print(f"jaxbiped (set 5, N = {knots}, at its own optimum):")
    ours = _jaxbiped(repeat, knots)
    print("IPOPT strong (same problem, warm re-solve):")
    ipopt = _ipopt(repeat, knots)
    return {
        "problem": f"paper set 5, N = {knots}, the defaults of docs/formulation.md",
        "repeat": repeat,
        "jaxbiped": ours,
        "ipopt_strong": ipopt,
        "ms_per_iteration_ratio_jaxbiped_over_ipopt": ours["warm_resolve"]["ms_per_iteration"]
        / ipopt["ms_per_iteration"],
    }


def table(res):
    j, i = res["jaxbiped"], res["ipopt_strong"]
    pieces = md_table(
        ["jaxbiped piece (jitted alone)", "ms", "compile (s)"],
        [(name, fmt(r["run_ms"]), fmt(r["compile_seconds"])) for name, r in j["pieces"].items()],
    )
    ipf = md_table(
        ["IPOPT function", "calls", "ms per call"],
        [(name, r["calls"], fmt(r["ms_per_call"])) for name, r in i["functions"].items()],
    )
    warm = md_table(
        ["warm re-solve (torso +0.5 kg)", "status", "iterations", "solve (s)", "ms per iteration"],
        [
            (
                f"jaxbiped, {name}",
                r["status"],
                r["iterations"],
                fmt(r["solve_seconds_median"]),
                fmt(r["ms_per_iteration"]),
            )
            for name, r in j["warm_resolve_variants"].items()
        ]
        + [
            (
                "IPOPT strong",
                i["status"],
                i["iterations"],
                fmt(i["solve_seconds_median"]),
                fmt(i["ms_per_iteration"]),
            )
        ],
    )
    return (
        f"{res['problem']}; medians of {res['repeat']} calls per piece.\n\n{pieces}\n\n{ipf}\n\n"
        f"IPOPT per iteration: its functions {fmt(i['functions_ms_per_iteration'])} ms, linear "
        f"algebra and the rest {fmt(i['linear_algebra_and_rest_ms_per_iteration'])} ms.\n\n{warm}"
        f"\n\njaxbiped / IPOPT ms per iteration (default options): "
        f"{fmt(res['ms_per_iteration_ratio_jaxbiped_over_ipopt'])}."
    )


def headline(res):
    return (
        f"ms per warm iteration, jaxbiped / IPOPT strong: "
        f"{fmt(res['ms_per_iteration_ratio_jaxbiped_over_ipopt'])}"
    )
