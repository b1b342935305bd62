"""Hock-Schittkowski problems: jaxbiped.nlp.minimize vs IPOPT (CasADi).

IPOPT: ``casadi.nlpsol('ipopt')`` with MUMPS and default options
(print_level 0).  jaxbiped: one ``jax.jit`` per problem; compile time is
measured separately, wall time is the median of ``--repeats`` runs after
compilation (``block_until_ready``).  Each solver's outcome on a problem:
``published`` (it reports success and the objective is within 1e-6,
relative to ``max(1, |f*|)``, of the published optimum, or below it by at
most 1e-4 at a point feasible to 1e-8: published optima are rounded and
IPOPT relaxes bounds by 1e-8), ``other_local
(it reports success at a point that passes the common feasibility check
to 1e-6 with another objective: a different local minimum, the known ones
listed in the problem's ``f_local``) or ``failed`` (no success reported, or
a reported success that fails the check).  Both solvers' final points are
checked by one evaluator of the problem's constraints and bounds
(``max_violation_checked``); a point that is feasible to 1e-8 with an
objective below the published optimum is flagged ``below_published``.

    python -m benchmarks nlp_vs_ipopt
"""

from __future__ import annotations

import statistics
import time

import jax
import jax.numpy as jnp

import jaxbiped  # noqa: F401  (float64)
from jaxbiped.nlp import DenseLUKKTSolver, SolverOptions, minimize
from jaxbiped.nlp.block_ldl import DenseLDLKKTSolver
from support.hock_schittkowski import ALL, casadi_namespace

from .tables import fmt, md_table

NAME = "nlp_vs_ipopt"
COMPARES = (
    "`jaxbiped.nlp.minimize` (dense KKT, one `jax.jit` per problem; the default condensed "
    "Cholesky, the unreduced LU, `DenseLUKKTSolver`, and the unreduced LDL^T, "
    "`block_ldl.DenseLDLKKTSolver`) against IPOPT through "
    "`casadi.nlpsol` (MUMPS, default options) on the Hock-Schittkowski problems of "
    "`support/hock_schittkowski.py`, every problem from its published start: the published "
    "optimum reached (to 1e-6), another local minimum, or a failure; iterations, wall time "
    "after compilation, compile time."
)
FULL = {"repeats": 5, "only": None}
QUICK = {"repeats": 2, "only": [1, 6, 10, 14, 71]}


def _rel(f, f_star):
    return abs(f - f_star) / max(1.0, abs(f_star))


def violation(p, x):
    """Largest constraint or bound violation of the point x, the same check for both solvers."""
    _, eq, ineq = p.jax_fns()
    x = jnp.asarray(x, dtype=float)
    lo, up = (jnp.asarray(b, dtype=float) for b in p.bounds())
    v = [jnp.max(jnp.maximum(lo - x, 0.0)), jnp.max(jnp.maximum(x - up, 0.0))]
    if eq is not None:
        v.append(jnp.max(jnp.abs(eq(x))))
    if ineq is not None:
        v.append(jnp.max(jnp.maximum(-ineq(x), 0.0)))
    return float(jnp.max(jnp.stack(v)))


def _checked(p, row, x, reported):
    """``row`` with the common feasibility check, the outcome and ``x``;
    ``reported``: the solver reported success."""
    row["max_violation_checked"] = violation(p, x)
    row["below_published"] = bool(
        row["fun"] < p.f_star - 1e-6 * max(1.0, abs(p.f_star))
        and row["max_violation_checked"] <= 1e-8
    )
    # a feasible point slightly below the published optimum is that optimum
    # (published values are rounded; IPOPT relaxes bounds by 1e-8)
    at_published = _rel(row["fun"], p.f_star) <= 1e-6 or (
        row["below_published"] and _rel(row["fun"], p.f_star) <= 1e-4
    )
    row["success"] = bool(reported and at_published)
    if row["success"]:
        row["outcome"] = "published"
    elif reported and row["max_violation_checked"] <= 1e-6:
        row["outcome"] = "other_local"
    else:
        row["outcome"] = "failed"
    row["x"] = [float(v) for v in x]
    return row


def run_ipopt(p, repeats):
    import casadi as ca

    M = casadi_namespace()
    x = ca.SX.sym("x", p.n)
    g, lbg, ubg = [], [], []
    if p.eq is not None:
        e = p.eq(x, M)
        g.append(e)
        lbg += [0.0] * e.shape[0]
        ubg += [0.0] * e.shape[0]
    if p.ineq is not None:
        e = p.ineq(x, M)
        g.append(e)
        lbg += [0.0] * e.shape[0]
        ubg += [ca.inf] * e.shape[0]
    nlp = {"x": x, "f": p.f(x, M)}
    if g:
        nlp["g"] = ca.vertcat(*g)
    solver = ca.nlpsol(
        "s", "ipopt", nlp, {"ipopt.print_level": 0, "print_time": 0, "ipopt.linear_solver": "mumps"}
    )
    lo, up = p.bounds()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        sol = solver(x0=list(p.x0), lbx=lo, ubx=up, lbg=lbg, ubg=ubg)
        times.append(time.perf_counter() - t)
    st = solver.stats()
    f = float(sol["f"])
    return _checked(
        p,
        dict(
            status=st["return_status"],
            iterations=int(st["iter_count"]),
            fun=f,
            wall_s=statistics.median(times),
        ),
        [float(v) for v in sol["x"].full().ravel()],
        bool(st["success"]),
    )


#: jaxbiped's columns: the result key and the solver options of each
VARIANTS = {
    "jax": SolverOptions(),
    "jax_lu": SolverOptions(kkt_solver=DenseLUKKTSolver()),
    "jax_ldl": SolverOptions(kkt_solver=DenseLDLKKTSolver()),
}


def run_jax(p, repeats, options=None):
    fun, eq, ineq = p.jax_fns()
    lo, up = p.bounds()
    opt = SolverOptions() if options is None else options
    solve = jax.jit(lambda x0: minimize(fun, x0, eq=eq, ineq=ineq, lower=lo, upper=up, options=opt))
    x0 = jnp.asarray(p.x0)
    t = time.perf_counter()
    compiled = solve.lower(x0).compile()
    compile_s = time.perf_counter() - t
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        res = jax.block_until_ready(compiled(x0))
        times.append(time.perf_counter() - t)
    f = float(res.fun)
    return _checked(
        p,
        dict(
            status=res.status_name,
            iterations=int(res.iterations),
            fun=f,
            wall_s=statistics.median(times),
            compile_s=compile_s,
            max_violation=float(res.max_violation),
            kkt_residual=float(res.kkt_residual),
        ),
        res.x.tolist(),
        bool(res.converged),
    )


def run(repeats, only):
    rows = []
    for p in ALL:
        if only and p.number not in only:
            continue
        ip = run_ipopt(p, repeats)
        ours = {k: run_jax(p, repeats, opt) for k, opt in VARIANTS.items()}
        rows.append(
            dict(
                problem=p.number,
                kind=p.kind,
                f_star=p.f_star,
                f_local=list(p.f_local),
                ipopt=ip,
                **ours,
            )
        )
        line = f"HS{p.number:<3}: IPOPT {ip['outcome']} {ip['iterations']} it"
        for k, jx in ours.items():
            line += (
                f" | {k} {jx['outcome']} {jx['iterations']} it {1e3 * jx['wall_s']:.2f} ms, "
                f"compile {jx['compile_s']:.1f} s ({jx['status']})"
            )
        print(line, flush=True)
    summary = {}
    for solver in ("ipopt", *VARIANTS):
        rr = [r[solver] for r in rows]
        summary[solver] = dict(
            solved=sum(r["success"] for r in rr),
            other_local=sum(r["outcome"] == "other_local" for r in rr),
            failed=sum(r["outcome"] == "failed" for r in rr),
            total=len(rr),
            below_published=sum(r["below_published"] for r in rr),
            median_iterations=statistics.median([r["iterations"] for r in rr]) if rr else None,
            median_wall_ms=1e3 * statistics.median([r["wall_s"] for r in rr]) if rr else None,
        )
    for k in VARIANTS:
        summary[k]["median_compile_s"] = (
            statistics.median([r[k]["compile_s"] for r in rows]) if rows else None
        )
    summary["median_wall_ratio_ipopt_over_jax"] = (
        statistics.median([r["ipopt"]["wall_s"] / r["jax"]["wall_s"] for r in rows])
        if rows
        else None
    )
    return dict(summary=summary, problems=rows, settings={"repeats": repeats})


def _outcome(r):
    """The row's outcome (files written before outcomes were recorded: success or not)."""
    return r.get("outcome", "published" if r["success"] else "failed")


def _ok(r):
    out = _outcome(r)
    if out == "published":
        return "yes"
    if out == "other_local":
        return "other local min" + (", below the published optimum" if r["below_published"] else "")
    return "no, below the published optimum" if r["below_published"] else "no"


def _counts(s):
    """'published / other local / failed of total' where recorded, else 'solved / total'."""
    if "other_local" in s:
        return f"{s['solved']} / {s['other_local']} / {s['failed']} of {s['total']}"
    return f"{s['solved']} / {s['total']}"


def table(res):
    s, rows = res["summary"], res["problems"]
    ratio = s.get("median_wall_ratio_ipopt_over_jax")
    if ratio is None:  # older files: the median of the per-problem ratios, from the same rows
        ratio = statistics.median([r["ipopt"]["wall_s"] / r["jax"]["wall_s"] for r in rows])
    head = md_table(
        [
            "solver",
            "published optimum / other local min / failed"
            if "other_local" in s["jax"]
            else "solved",
            "median iterations",
            "median wall (ms)",
            "median compile (s)",
        ],
        [
            (
                "IPOPT (casadi, MUMPS)",
                _counts(s["ipopt"]),
                fmt(s["ipopt"]["median_iterations"]),
                fmt(s["ipopt"]["median_wall_ms"]),
                "-",
            ),
            *(
                (
                    label,
                    _counts(s[k]),
                    fmt(s[k]["median_iterations"]),
                    fmt(s[k]["median_wall_ms"]),
                    fmt(s[k]["median_compile_s"]),
                )
                for k, label in (
                    ("jax", "`jaxbiped.nlp.minimize` (dense, default)"),
                    ("jax_lu", "`jaxbiped.nlp.minimize` (`DenseLUKKTSolver`)"),
                    ("jax_ldl", "`jaxbiped.nlp.minimize` (`DenseLDLKKTSolver`)"),
                )
                if k in s
            ),
        ],
    )
    lu, ldl = "jax_lu" in s, "jax_ldl" in s
    per = md_table(
        [
            "HS",
            "kind",
            "IPOPT ok",
            "IPOPT it",
            "IPOPT ms",
            "jax ok",
            "jax status",
            "jax it",
            "jax ms",
            "jax compile (s)",
            *(("LU ok", "LU status", "LU it", "LU ms") if lu else ()),
            *(("LDL ok", "LDL status", "LDL it", "LDL ms") if ldl else ()),
        ],
        [
            (
                r["problem"],
                r["kind"],
                _ok(r["ipopt"]),
                r["ipopt"]["iterations"],
                fmt(1e3 * r["ipopt"]["wall_s"]),
                _ok(r["jax"]),
                r["jax"]["status"],
                r["jax"]["iterations"],
                fmt(1e3 * r["jax"]["wall_s"]),
                fmt(r["jax"]["compile_s"], 2),
                *(
                    (
                        _ok(r["jax_lu"]),
                        r["jax_lu"]["status"],
                        r["jax_lu"]["iterations"],
                        fmt(1e3 * r["jax_lu"]["wall_s"]),
                    )
                    if lu
                    else ()
                ),
                *(
                    (
                        _ok(r["jax_ldl"]),
                        r["jax_ldl"]["status"],
                        r["jax_ldl"]["iterations"],
                        fmt(1e3 * r["jax_ldl"]["wall_s"]),
                    )
                    if ldl
                    else ()
                ),
            )
            for r in rows
        ],
    )
    return (
        head + f"\n\nMedian over the problems of IPOPT's wall time / jaxbiped's: {fmt(ratio)}. "
        "`ok`: the published optimum reached (yes), another local minimum (a reported success "
        "at a point feasible to 1e-6), or a failure (no).\n\n" + per
    )


def headline(res):
    s, rows = res["summary"], res["problems"]
    ratio = s.get("median_wall_ratio_ipopt_over_jax") or statistics.median(
        [r["ipopt"]["wall_s"] / r["jax"]["wall_s"] for r in rows]
    )
    if "other_local" in s["jax"]:
        counts = (
            f"published optimum {s['jax']['solved']}, other local min {s['jax']['other_local']}, "
            f"failed {s['jax']['failed']} of {s['jax']['total']} (IPOPT {s['ipopt']['solved']}, "
            f"{s['ipopt']['other_local']}, {s['ipopt']['failed']})"
        )
        for k, name in (("jax_lu", "DenseLUKKTSolver"), ("jax_ldl", "DenseLDLKKTSolver")):
            if k in s:
                counts += f"; with {name} {s[k]['solved']}, {s[k]['other_local']}, {s[k]['failed']}"
    else:
        counts = f"solved {s['jax']['solved']}/{s['jax']['total']} (IPOPT {s['ipopt']['solved']})"
    return f"{counts}; IPOPT / jaxbiped wall time after compile, median {fmt(ratio)}"
