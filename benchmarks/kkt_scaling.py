"""KKT factor+solve and derivative-evaluation cost: structured vs dense.

Collocation-like problem with 14 variables per knot (q 5, dq 5, u 4),
10 trapezoid dynamics defects per interval, 10 periodicity rows linking knot
N and knot 0, and 3 inequality rows per knot, in the decision-vector order
of ``jaxbiped.gait.transcription`` (q_0..q_N, dq_0..dq_N, u_0..u_{N-1}).
The structured KKT solve is timed with both chain eliminations
(sequential scan, the default, and odd-even cyclic reduction). Everything is
timed after JIT (median of ``--reps`` runs, each blocked until
ready); compile time is reported separately.

    python -m benchmarks kkt_scaling
"""

from __future__ import annotations

import json
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxbiped  # noqa: F401  (float64)
from jaxbiped.nlp.linalg import DenseDerivatives, DenseKKTSolver
from jaxbiped.nlp.structured import (
    BlockStructure,
    StructuredDerivatives,
    StructuredKKTSolver,
    detect_sparsity,
    stacked_var_block,
)

from .tables import fmt, md_table

NAME = "kkt_scaling"
COMPARES = (
    "The structured KKT solver (block factorisation of the collocation chain, sequential "
    "and cyclic elimination) and structured derivatives against the dense ones, on a "
    "collocation-like NLP with the gait's layout (14 variables per knot, trapezoid "
    "defects, periodicity rows, 3 inequalities per knot), as N grows."
)
FULL = {"knots": [30, 60, 120, 240], "reps": 7, "dense_reps": 3, "dense_max": 240}
QUICK = {"knots": [20, 40], "reps": 3, "dense_reps": 2, "dense_max": 40}

NQ, NU = 5, 4


def problem(N, h=0.02, seed=0):
    rng = np.random.default_rng(seed)
    A = jnp.asarray(rng.standard_normal((NQ, NQ)) * 0.5)
    Bu = jnp.asarray(rng.standard_normal((NQ, NU)))
    nq = (N + 1) * NQ

    def split(x):
        q = x[:nq].reshape(N + 1, NQ)
        dq = x[nq : 2 * nq].reshape(N + 1, NQ)
        u = x[2 * nq :].reshape(N, NU)
        return q, dq, u

    def accel(q, dq, u):
        # a nonlinear 5-dof "robot": gravity-like, coupling, damping, actuation
        return (
            -9.81 * jnp.sin(q @ A.T)
            - 0.1 * dq * jnp.cos(q)
            + u @ Bu.T
            - 0.05 * jnp.tanh(q) * jnp.sum(dq**2, axis=-1, keepdims=True)
        )

    def fun(x):
        q, dq, u = split(x)
        return h * jnp.sum(u**2) + h * jnp.sum(jnp.sqrt((u * dq[:-1, :NU]) ** 2 + 1e-4))

    def eq(x):
        q, dq, u = split(x)
        a0 = accel(q[:-1], dq[:-1], u)
        a1 = accel(q[1:], dq[1:], u)
        d1 = q[1:] - q[:-1] - 0.5 * h * (dq[1:] + dq[:-1])
        d2 = dq[1:] - dq[:-1] - 0.5 * h * (a0 + a1)
        defects = jnp.concatenate([d1, d2], axis=1).ravel()
        per = jnp.concatenate([q[N] - jnp.flip(q[0]), dq[N] - 0.5 * jnp.flip(dq[0])])
        return jnp.concatenate([defects, per])

    def ineq(x):
        q, dq, u = split(x)
        uu = jnp.concatenate([u, u[-1:]])
        c1 = 1.0 - jnp.sum(jnp.sin(q) ** 2, axis=1)  # "clearance"
        c2 = 2.0 + jnp.cos(q[:, 0]) * uu[:, 0] - dq[:, 1] * q[:, 2]  # "normal force"
        c3 = 4.0 - jnp.sum(uu**2, axis=1) * 0.01  # "friction"
        return jnp.stack([c1, c2, c3], axis=1).ravel()

    n = 2 * nq + N * NU
    x0 = 0.1 * rng.standard_normal(n)
    vb = stacked_var_block((N + 1, NQ), (N + 1, NQ), (N, NU))
    return fun, eq, ineq, x0, vb


def z_functions(fun, eq, ineq, n, me, mi, rng):
    Dc = jnp.asarray(rng.uniform(0.5, 2.0, me + mi))
    y = jnp.asarray(rng.standard_normal(me + mi))

    def c(z):
        return Dc * jnp.concatenate([eq(z[:n]), ineq(z[:n]) - z[n:]])

    def lag(z):
        return fun(z[:n]) + jnp.dot(y, c(z))

    return c, lag


def timeit(f, *a, reps):
    t0 = time.perf_counter()
    jax.block_until_ready(f(*a))
    compile_s = time.perf_counter() - t0
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        jax.block_until_ready(f(*a))
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), compile_s


def run_one(N, reps, dense, dense_reps):
    fun, eq, ineq, x0, vb = problem(N)
    t0 = time.perf_counter()
    pat = detect_sparsity(fun, eq, ineq, x0)
    S = BlockStructure.from_patterns(pat, vb)
    setup_s = time.perf_counter() - t0
    n, me, mi = S.n, S.m_eq, S.m_in
    m, Nz = me + mi, n + mi
    rng = np.random.default_rng(1)
    c, lag = z_functions(fun, eq, ineq, n, me, mi, rng)
    z = jnp.asarray(np.concatenate([x0, rng.uniform(0.1, 1.0, mi)]))
    sigma = jnp.asarray(rng.uniform(0.0, 1.0, Nz))
    r_x = jnp.asarray(rng.standard_normal(Nz))
    r_c = jnp.asarray(rng.standard_normal(m))
    row = dict(
        N=N,
        n=n,
        m_eq=me,
        m_in=mi,
        kkt_dim=Nz + m,
        blocks=S.nblocks,
        block_size=S.bsize,
        rows_per_block=S.rsize,
        border=S.nborder,
        jac_colors=S.n_jac_colors,
        hess_colors=S.n_hess_colors,
        setup_s=setup_s,
    )

    def measure_kkt(H, J, K, tag, reps):
        @jax.jit
        def kkt(H, J, sigma_, r_x_, r_c_):
            # delta_w large enough that the inertia test passes
            return K.factor_and_solve(H, J, sigma_, 10.0, 1e-8, r_x_, r_c_)

        row[f"{tag}_kkt_s"], row[f"{tag}_kkt_compile_s"] = timeit(
            kkt, H, J, sigma, r_x, r_c, reps=reps
        )
        (dx, dy), ok = kkt(H, J, sigma, r_x, r_c)
        return np.concatenate([dx, dy]), bool(ok)

    def measure(D, K, tag, reps):
        @jax.jit
        def derivs(z_):
            return D.jacobian(c, z_), D.hessian(lag, z_)

        row[f"{tag}_deriv_s"], row[f"{tag}_deriv_compile_s"] = timeit(derivs, z, reps=reps)
        J, H = derivs(z)
        return measure_kkt(H, J, K, tag, reps), (H, J)

    (sol_s, ok_s), (H, J) = measure(
        StructuredDerivatives(S), StructuredKKTSolver(), "structured", reps
    )
    row["structured_inertia_ok"] = ok_s
    # the same structured system, chain eliminated by odd-even reduction
    sol_c, ok_c = measure_kkt(H, J, StructuredKKTSolver(elimination="cyclic"), "cyclic", reps)
    row["cyclic_inertia_ok"] = ok_c
    row["max_abs_diff_cyclic_vs_sequential"] = float(np.max(np.abs(sol_c - sol_s)))
    if dense:
        (sol_d, ok_d), _ = measure(DenseDerivatives(), DenseKKTSolver(), "dense", dense_reps)
        row["dense_inertia_ok"] = ok_d
        row["max_abs_diff_solution"] = float(np.max(np.abs(sol_s - sol_d)))
    return row


def run(knots, reps, dense_reps, dense_max):
    rows = []
    for N in knots:
        rows.append(run_one(N, reps, dense=N <= dense_max, dense_reps=dense_reps))
        print(json.dumps(rows[-1]), flush=True)
    return dict(
        rows=rows,
        settings=dict(
            reps=reps,
            dense_reps=dense_reps,
            note="medians after JIT; *_compile_s = first call incl. compile",
        ),
    )


def table(res):
    ms = lambda r, k: fmt(1e3 * r[k]) if r.get(k) is not None else "-"  # noqa: E731
    s = lambda r, k: fmt(r[k], 2) if r.get(k) is not None else "-"  # noqa: E731
    rows = [
        (
            r["N"],
            r["kkt_dim"],
            ms(r, "structured_kkt_s"),
            ms(r, "cyclic_kkt_s"),
            ms(r, "dense_kkt_s"),
            ms(r, "structured_deriv_s"),
            ms(r, "dense_deriv_s"),
            f"{s(r, 'structured_kkt_compile_s')} / {s(r, 'cyclic_kkt_compile_s')} / "
            f"{s(r, 'dense_kkt_compile_s')}",
            fmt(r["max_abs_diff_cyclic_vs_sequential"], 2),
        )
        for r in res["rows"]
    ]
    return (
        "KKT: one factorisation plus refined solve (ms), structured with the sequential and "
        "the cyclic chain elimination, and dense; J+H: Jacobian plus Hessian (ms); compile: "
        "seconds to compile the KKT program, sequential / cyclic / dense; last column: the "
        "largest difference between the two structured solutions.\n\n"
        + md_table(
            [
                "N",
                "KKT size",
                "KKT seq",
                "KKT cyclic",
                "KKT dense",
                "J+H structured",
                "J+H dense",
                "compile (s)",
                "cyclic - seq",
            ],
            rows,
        )
    )


def headline(res):
    r = [r for r in res["rows"] if r.get("dense_kkt_s")][-1]
    lo, hi = res["rows"][0], res["rows"][-1]
    return (
        f"structured KKT solve x{fmt(hi['structured_kkt_s'] / lo['structured_kkt_s'])} from "
        f"N = {lo['N']} to {hi['N']}; dense / structured at N = {r['N']}: "
        f"{fmt(r['dense_kkt_s'] / r['structured_kkt_s'])}"
    )
