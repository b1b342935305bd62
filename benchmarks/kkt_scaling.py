"""KKT factor+solve and derivative-evaluation cost: structured vs dense.

Collocation-like problem with 14 variables per knot (q 5, dq 5, u 4),
10 trapezoid dynamics defects per interval, 10 periodicity rows linking knot
N and knot 0, and 3 inequality rows per knot, in the decision-vector order
of ``jaxbiped.gait.transcription`` (q_0..q_N, dq_0..dq_N, u_0..u_{N-1}).
The structured KKT solve is timed with both chain eliminations
(sequential scan, the default, and odd-even cyclic reduction). Everything is
timed after JIT (median of ``--reps`` runs, each blocked until
ready); compile time is reported separately.  Writes
``benchmarks/results/kkt_scaling.json`` and prints a table.

    python benchmarks/kkt_scaling.py [--knots 30 60 120 240] [--reps 7]
                                     [--dense-reps 3] [--dense-max 240]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxbiped  # noqa: F401  (float64)
from jaxbiped.io import atomic_write_bytes, machine_info, package_versions
from jaxbiped.nlp.linalg import DenseDerivatives, DenseKKTSolver
from jaxbiped.nlp.structured import (BlockStructure, StructuredDerivatives,
                                     StructuredKKTSolver, detect_sparsity,
                                     stacked_var_block)

NQ, NU = 5, 4


def problem(N, h=0.02, seed=0):
    rng = np.random.default_rng(seed)
    A = jnp.asarray(rng.standard_normal((NQ, NQ)) * 0.5)
    Bu = jnp.asarray(rng.standard_normal((NQ, NU)))
    nq = (N + 1) * NQ

    def split(x):
        q = x[:nq].reshape(N + 1, NQ)
        dq = x[nq:2 * nq].reshape(N + 1, NQ)
        u = x[2 * nq:].reshape(N, NU)
        return q, dq, u

    def accel(q, dq, u):
        # a nonlinear 5-dof "robot": gravity-like, coupling, damping, actuation
        return (-9.81 * jnp.sin(q @ A.T) - 0.1 * dq * jnp.cos(q) + u @ Bu.T
                - 0.05 * jnp.tanh(q) * jnp.sum(dq**2, axis=-1, keepdims=True))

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
        c1 = 1.0 - jnp.sum(jnp.sin(q) ** 2, axis=1)          # "clearance"
        c2 = 2.0 + jnp.cos(q[:, 0]) * uu[:, 0] - dq[:, 1] * q[:, 2]  # "normal force"
        c3 = 4.0 - jnp.sum(uu**2, axis=1) * 0.01             # "friction"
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
    row = dict(N=N, n=n, m_eq=me, m_in=mi, kkt_dim=Nz + m, blocks=S.nblocks,
               block_size=S.bsize, rows_per_block=S.rsize, border=S.nborder,
               jac_colors=S.n_jac_colors, hess_colors=S.n_hess_colors, setup_s=setup_s)

    def measure_kkt(H, J, K, tag, reps):
        @jax.jit
        def kkt(H, J, sigma_, r_x_, r_c_):
            # delta_w large enough that the inertia test passes
            return K.factor_and_solve(H, J, sigma_, 10.0, 1e-8, r_x_, r_c_)

        row[f"{tag}_kkt_s"], row[f"{tag}_kkt_compile_s"] = timeit(
            kkt, H, J, sigma, r_x, r_c, reps=reps)
        (dx, dy), ok = kkt(H, J, sigma, r_x, r_c)
        return np.concatenate([dx, dy]), bool(ok)

    def measure(D, K, tag, reps):
        @jax.jit
        def derivs(z_):
            return D.jacobian(c, z_), D.hessian(lag, z_)

        row[f"{tag}_deriv_s"], row[f"{tag}_deriv_compile_s"] = timeit(derivs, z, reps=reps)
        J, H = derivs(z)
        return measure_kkt(H, J, K, tag, reps), (H, J)

    (sol_s, ok_s), (H, J) = measure(StructuredDerivatives(S), StructuredKKTSolver(),
                                    "structured", reps)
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


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--knots", type=int, nargs="+", default=[30, 60, 120, 240])
    ap.add_argument("--reps", type=int, default=7)
    ap.add_argument("--dense-reps", type=int, default=3)
    ap.add_argument("--dense-max", type=int, default=240,
                    help="largest N timed with the dense solver")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "results",
                                                  "kkt_scaling.json"))
    a = ap.parse_args()
    rows = []
    for N in a.knots:
        rows.append(run_one(N, a.reps, dense=N <= a.dense_max, dense_reps=a.dense_reps))
        print(json.dumps(rows[-1]), flush=True)
    meta = dict(machine=machine_info(), versions=package_versions(),
                reps=a.reps, dense_reps=a.dense_reps,
                note="medians after JIT; *_compile_s = first call incl. compile; "
                     "timings on a shared machine are noisy, see machine.load_average")
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    atomic_write_bytes(a.out, json.dumps(dict(meta=meta, rows=rows), indent=1).encode())

    def ms(r, k):
        v = r.get(k)
        return f"{1e3 * v:9.2f}" if v is not None else "        -"

    print()
    print(f"{'N':>4} {'n':>5} {'m':>5} {'colJ':>4} {'colH':>4} {'brd':>3} | "
          f"{'KKT str ms':>10} {'KKT cyc ms':>10} {'KKT dns ms':>10} | "
          f"{'J+H str ms':>10} {'J+H dns ms':>10}")
    for r in rows:
        print(f"{r['N']:4d} {r['n']:5d} {r['m_eq'] + r['m_in']:5d} {r['jac_colors']:4d} "
              f"{r['hess_colors']:4d} {r['border']:3d} | {ms(r, 'structured_kkt_s'):>10} "
              f"{ms(r, 'cyclic_kkt_s'):>10} "
              f"{ms(r, 'dense_kkt_s'):>10} | {ms(r, 'structured_deriv_s'):>10} "
              f"{ms(r, 'dense_deriv_s'):>10}")
    print(f"\nwritten {a.out}")


if __name__ == "__main__":
    main()
