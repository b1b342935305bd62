"""One-step periodic gait of docs/formulation.md section 2, transcribed for IPOPT.

Decision vector (850 numbers for N = 60), in this order::

    w = [q_0, q_1, ..., q_N,        # (N+1) x 5, knot-major: w[5k:5k+5] = q_k
         dq_0, ..., dq_N,           # (N+1) x 5, offset 5(N+1)
         u_0, ..., u_{N-1}]         # N x 4,     offset 10(N+1)

i.e. ``w = concatenate([q.ravel(), dq.ravel(), u.ravel()])`` with numpy's
C order; `pack` / `unpack` convert. Solutions are exchanged as
``.npz`` with arrays ``t (N+1,)``, ``q (N+1,5)``, ``dq (N+1,5)``, ``u (N,4)``.

Parameter vector (one compiled problem serves every mass set and every
continuation stage)::

    p = [m1..m5 (kg), eps2, w_cot, w_u2, T (s), d (m)]

Objective: ``w_cot * COT_reg(eps2) + w_u2 * sum_k |u_k|^2 h`` where
``COT_reg = sum_k sum_n (sqrt(P1^2+eps2) + sqrt(P2^2+eps2))/2 h/(M g d)``,
``P1 = u_n(k) q'_n(k)``, ``P2 = u_n(k) q'_n(k+1)``, n over the 4 actuated
joints. Weights are where the objective scaling goes.

Constraints (g, in this order):

    defects      10 N   trapezoid + zero-order hold, interval-major, [q; dq]
    Fy           N+1    stance normal force at knot k with u_k (knot N: u_{N-1}) >= 0
    clearance    N-1    swing foot height at knots 1..N-1 >= 0 (>= 0.02 at 5..N-5)
    foot_end     2      foot_sw(q_N) = (d, 0)
    periodic     10     [q_0; dq_0] = relabel(impact(q_N, dq_N))
    impulse_y    1      normal impulse at touchdown >= 0
    lift_vy      1      old stance foot vertical velocity after impact >= 0

The two redundant constraints of docs/formulation.md (foot_sw(q_0) = (-d, 0);
height >= 0 at knots 0 and N) are left out by default (same feasible set,
LICQ holds); ``redundant=True`` appends them, and `max_violation`
always reports them.

Two builders of the same problem:

* ``variant="naive"``: one MX graph written plainly knot by knot, with
  ``casadi.solve(D, rhs)`` for the accelerations and the impact KKT system,
  IPOPT on CasADi's virtual machine (no code generation).
* ``variant="strong"``: per-block SX Functions (closed-form Cholesky) for the
  N intervals, the endpoints and the N-1 clearance knots, each with its own
  exact Jacobian and exact Hessian of its Lagrangian (`nlp_functions`),
  mapped over the copies and summed into the sparse global matrices; f, g,
  their derivatives and the Hessian are generated as C, compiled once by gcc
  and cached under ``support/_cache`` keyed by a hash of the C source and
  flags; IPOPT + MUMPS.

Any start: ``solve_from(solver, masses, q, dq, u)`` (or
``solver.solve(masses, w0=pack(q, dq, u))``) runs the continuation from a
given trajectory.
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from . import model as bm

N_DEFAULT = 60
T_DEFAULT = 0.6
D_DEFAULT = 0.6
CLEAR_MIN = 0.02
CLEAR_SKIP = 5
NP = 10  # parameter count
CACHE_DIR = Path(__file__).resolve().parents[1] / "_cache"


# --------------------------------------------------------------------------
# vector layout
# --------------------------------------------------------------------------
def n_vars(N=N_DEFAULT):
    return 10 * (N + 1) + 4 * N


def pack(q, dq, u):
    """The decision vector w of q (N+1, 5), dq (N+1, 5), u (N, 4) (rad, rad/s, N m)."""
    return np.concatenate([np.ravel(q), np.ravel(dq), np.ravel(u)])


def check_trajectory(q, dq, u, N=N_DEFAULT):
    """q, dq, u as float arrays of shapes (N+1, 5), (N+1, 5), (N, 4), all finite.

    Raises ValueError naming the first field that is not.
    """
    out = []
    for name, a, shape in (("q", q, (N + 1, 5)), ("dq", dq, (N + 1, 5)), ("u", u, (N, 4))):
        a = np.asarray(a, dtype=float)
        if a.shape != shape:
            raise ValueError(f"{name} must have shape {shape} for N = {N}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be finite")
        out.append(a)
    return tuple(out)


def unpack(w, N=N_DEFAULT):
    w = np.asarray(w, dtype=float).ravel()
    n1 = 5 * (N + 1)
    q = w[:n1].reshape(N + 1, 5)
    dq = w[n1 : 2 * n1].reshape(N + 1, 5)
    u = w[2 * n1 :].reshape(N, 4)
    return q, dq, u


def params(masses, eps2=0.01, w_cot=1.0, w_u2=0.0, T=T_DEFAULT, d=D_DEFAULT):
    return np.concatenate([np.asarray(masses, float).ravel(), [eps2, w_cot, w_u2, T, d]])


def _split_p(p):
    return p[0:5], p[5], p[6], p[7], p[8], p[9]


def clearance_lower(N=N_DEFAULT):
    """Lower bounds of swing-foot height at knots 1..N-1."""
    k = np.arange(1, N)
    return np.where((k >= CLEAR_SKIP) & (k <= N - CLEAR_SKIP), CLEAR_MIN, 0.0)


# --------------------------------------------------------------------------
# symbolic pieces shared by both builders
# --------------------------------------------------------------------------
def _interval_expr(qk, dqk, qk1, dqk1, uk, p, h, solve):
    m, eps2, _, _, _, d = _split_p(p)
    M = ca.sum1(m)
    fk = bm.accel(qk, dqk, uk, m, solve)
    fk1 = bm.accel(qk1, dqk1, uk, m, solve)
    defect = ca.vertcat(qk1 - qk - h / 2 * (dqk + dqk1), dqk1 - dqk - h / 2 * (fk + fk1))
    Fy = M * (bm.com_y_accel(qk, dqk, fk, m) + bm.G_ACC)
    P1 = uk * dqk[:4]
    P2 = uk * dqk1[:4]
    cot = ca.sum1(ca.sqrt(P1**2 + eps2) + ca.sqrt(P2**2 + eps2)) / 2 * h / (M * bm.G_ACC * d)
    u2 = ca.sumsqr(uk) * h
    return defect, Fy, cot, u2


def _endpoint_expr(q0, dq0, qN, dqN, uN1, p, solve):
    """Constraints at the ends: Fy at knot N, foot at (d,0), periodicity, impact signs."""
    m, _, _, _, _, d = _split_p(p)
    M = ca.sum1(m)
    fN = bm.accel(qN, dqN, uN1, m, solve)
    FyN = M * (bm.com_y_accel(qN, dqN, fN, m) + bm.G_ACC)
    foot = bm.point(qN, bm._FOOT_COEFFS) - ca.vertcat(d, 0)
    qp, dqp, F, v_old = bm.impact(qN, dqN, m, solve)
    periodic = ca.vertcat(q0 - qp, dq0 - dqp)
    return FyN, foot, periodic, F[1], v_old[1]


def _bounds(N, redundant):
    lbg = np.concatenate(
        [
            np.zeros(10 * N),
            np.zeros(N + 1),
            clearance_lower(N),
            np.zeros(2),
            np.zeros(10),
            [0.0, 0.0],
        ]
    )
    ubg = np.concatenate(
        [
            np.zeros(10 * N),
            np.full(N + 1, np.inf),
            np.full(N - 1, np.inf),
            np.zeros(12),
            [np.inf, np.inf],
        ]
    )
    if redundant:
        lbg = np.concatenate([lbg, np.zeros(4)])
        ubg = np.concatenate([ubg, [0.0, 0.0, np.inf, np.inf]])
    return lbg, ubg


def _redundant_expr(q0, qN, p):
    d = p[9]
    foot0 = bm.point(q0, bm._FOOT_COEFFS) - ca.vertcat(-d, 0)
    return ca.vertcat(foot0, bm.point(q0, bm._FOOT_COEFFS)[1], bm.point(qN, bm._FOOT_COEFFS)[1])


def build_naive(N=N_DEFAULT, redundant=False):
    """Whole-problem MX graph written plainly (casadi.solve for q'')."""
    w = ca.MX.sym("w", n_vars(N))
    p = ca.MX.sym("p", NP)
    n1 = 5 * (N + 1)
    q = [w[5 * k : 5 * k + 5] for k in range(N + 1)]
    dq = [w[n1 + 5 * k : n1 + 5 * k + 5] for k in range(N + 1)]
    u = [w[2 * n1 + 4 * k : 2 * n1 + 4 * k + 4] for k in range(N)]
    h = p[8] / N
    defects, Fys, cots, u2s = [], [], [], []
    for k in range(N):
        dft, Fy, c, s = _interval_expr(q[k], dq[k], q[k + 1], dq[k + 1], u[k], p, h, "solve")
        defects.append(dft)
        Fys.append(Fy)
        cots.append(c)
        u2s.append(s)
    FyN, foot, periodic, Fimp, vlift = _endpoint_expr(
        q[0], dq[0], q[N], dq[N], u[N - 1], p, "solve"
    )
    clear = [bm.point(q[k], bm._FOOT_COEFFS)[1] for k in range(1, N)]
    g = [
        ca.vertcat(*defects),
        ca.vertcat(*Fys, FyN),
        ca.vertcat(*clear),
        foot,
        periodic,
        Fimp,
        vlift,
    ]
    if redundant:
        g.append(_redundant_expr(q[0], q[N], p))
    f = p[6] * sum(cots) + p[7] * sum(u2s)
    return {"x": w, "p": p, "f": f, "g": ca.vertcat(*g)}


def interval_function(N=N_DEFAULT):
    """SX Function (qk, dqk, qk1, dqk1, uk, p) -> (defect (10), Fy_k, [COT_reg_k, u2_k]).

    The transcription of one interval k (h = T/N) with the closed-form model.
    """
    qk, dqk, qk1, dqk1 = (ca.SX.sym(s, 5) for s in ("qk", "dqk", "qk1", "dqk1"))
    uk = ca.SX.sym("uk", 4)
    ps = ca.SX.sym("p", NP)
    dft, Fy, c, s = _interval_expr(qk, dqk, qk1, dqk1, uk, ps, ps[8] / N, "chol")
    return ca.Function(
        "interval",
        [qk, dqk, qk1, dqk1, uk, ps],
        [dft, Fy, ca.vertcat(c, s)],
        ["qk", "dqk", "qk1", "dqk1", "uk", "p"],
        ["defect", "Fy", "cost"],
    )


def build_strong(N=N_DEFAULT, redundant=False, epigraph=False):
    """Per-interval SX Function mapped over N intervals, assembled in MX.

    With ``epigraph=True`` the regularised |P| terms become slack variables
    s >= 0 with s^2 - P^2 >= eps2 (an exact reformulation: at the optimum
    s = sqrt(P^2 + eps2)); the 8 N slacks follow the 850 numbers in x,
    interval-major, [P1 of joints 1..4, P2 of joints 1..4], and their
    constraints follow all others in g.
    """
    f_map = interval_function(N).map(N)
    ps = ca.SX.sym("p", NP)
    q0, dq0, qN, dqN = (ca.SX.sym(s, 5) for s in ("q0", "dq0", "qN", "dqN"))
    uN1 = ca.SX.sym("uN1", 4)
    FyN, foot, periodic, Fimp, vlift = _endpoint_expr(q0, dq0, qN, dqN, uN1, ps, "chol")
    end_out = [FyN, foot, periodic, Fimp, vlift]
    if redundant:
        end_out.append(_redundant_expr(q0, qN, ps))
    f_end = ca.Function("endpoints", [q0, dq0, qN, dqN, uN1, ps], [ca.vertcat(*end_out)])
    qs = ca.SX.sym("q", 5)
    f_clear = ca.Function("clear", [qs], [bm.point(qs, bm._FOOT_COEFFS)[1]]).map(N - 1)

    nx = n_vars(N)
    x = ca.MX.sym("x", nx + (8 * N if epigraph else 0))
    w = x[:nx]
    p = ca.MX.sym("p", NP)
    n1 = 5 * (N + 1)
    Q = ca.reshape(w[:n1], 5, N + 1)  # column k = q_k
    DQ = ca.reshape(w[n1 : 2 * n1], 5, N + 1)
    U = ca.reshape(w[2 * n1 : nx], 4, N)
    D_, FY, CU = f_map(Q[:, :N], DQ[:, :N], Q[:, 1:], DQ[:, 1:], U, ca.repmat(p, 1, N))
    E = f_end(Q[:, 0], DQ[:, 0], Q[:, N], DQ[:, N], U[:, N - 1], p)
    C = f_clear(Q[:, 1:N])
    g = [ca.vec(D_), FY.T, E[0], C.T, E[1:]]
    u2 = ca.sum2(CU[1, :])
    if epigraph:
        Sl = ca.reshape(x[nx:], 8, N)
        P = ca.vertcat(U * DQ[:4, :N], U * DQ[:4, 1:])
        g.append(ca.vec(Sl**2 - P**2) - p[5])
        M = ca.sum1(p[0:5])
        cot = ca.sum1(ca.sum2(Sl)) / 2 * (p[8] / N) / (M * bm.G_ACC * p[9])
    else:
        cot = ca.sum2(CU[0, :])
    f = p[6] * cot + p[7] * u2
    return {"x": x, "p": p, "f": f, "g": ca.vertcat(*g)}


# --------------------------------------------------------------------------
# per-block exact derivatives (what the compiled library evaluates)
# --------------------------------------------------------------------------
@dataclass(frozen=True)
class _Block:
    """A piece of the NLP repeated over columns: local x indices and g rows.

    `fn`: SX Function (z, p) -> (g_local, f_local); column j of `idx`
    (n_z, n) holds the global x indices of z in copy j, column j of `rows`
    (n_g, n) the global rows of its constraints.
    """

    fn: ca.Function
    idx: np.ndarray
    rows: np.ndarray


def _knot_indices(N):
    n1 = 5 * (N + 1)

    def q(k):
        return np.arange(5 * k, 5 * k + 5)

    def dq(k):
        return n1 + np.arange(5 * k, 5 * k + 5)

    def u(k):
        return 2 * n1 + np.arange(4 * k, 4 * k + 4)

    return q, dq, u


def nlp_blocks(N=N_DEFAULT, redundant=False, epigraph=False):
    """The NLP of `build_strong` as three blocks: N intervals, the endpoints, N-1 knots.

    Every constraint row belongs to exactly one block and the objective is a
    sum over the intervals, so the Lagrangian is a sum of block Lagrangians
    and each block's exact Hessian (at most 32 x 32) is formed on its own.
    """
    iq, idq, iu = _knot_indices(N)
    nx = n_vars(N)
    ps = ca.SX.sym("p", NP)
    # the N intervals
    qk, dqk, qk1, dqk1 = (ca.SX.sym(s, 5) for s in ("qk", "dqk", "qk1", "dqk1"))
    uk = ca.SX.sym("uk", 4)
    dft, Fy, cot, u2 = _interval_expr(qk, dqk, qk1, dqk1, uk, ps, ps[8] / N, "chol")
    z = [qk, dqk, qk1, dqk1, uk]
    g = [dft, Fy]
    idx = [np.concatenate([iq(k), idq(k), iq(k + 1), idq(k + 1), iu(k)]) for k in range(N)]
    rows = [np.concatenate([np.arange(10 * k, 10 * k + 10), [10 * N + k]]) for k in range(N)]
    n_base = 12 * N + 14 + (4 if redundant else 0)
    if epigraph:
        sl = ca.SX.sym("s", 8)
        P = ca.vertcat(uk * dqk[:4], uk * dqk1[:4])
        z.append(sl)
        g.append(sl**2 - P**2 - ps[5])
        cot = ca.sum1(sl) / 2 * (ps[8] / N) / (ca.sum1(ps[0:5]) * bm.G_ACC * ps[9])
        idx = [np.concatenate([i, nx + 8 * k + np.arange(8)]) for k, i in enumerate(idx)]
        rows = [np.concatenate([r, n_base + 8 * k + np.arange(8)]) for k, r in enumerate(rows)]
    f = ps[6] * cot + ps[7] * u2
    interval = _Block(
        ca.Function("interval_block", [ca.vertcat(*z), ps], [ca.vertcat(*g), f]),
        np.stack(idx, axis=1),
        np.stack(rows, axis=1),
    )
    # the endpoints: Fy at knot N, foot, periodicity, impact signs (+ redundant)
    q0, dq0, qN, dqN = (ca.SX.sym(s, 5) for s in ("q0", "dq0", "qN", "dqN"))
    uN1 = ca.SX.sym("uN1", 4)
    FyN, foot, periodic, Fimp, vlift = _endpoint_expr(q0, dq0, qN, dqN, uN1, ps, "chol")
    g = [FyN, foot, periodic, Fimp, vlift]
    rows = [[11 * N], 12 * N + np.arange(14)]
    if redundant:
        g.append(_redundant_expr(q0, qN, ps))
        rows.append(12 * N + 14 + np.arange(4))
    zend = ca.vertcat(q0, dq0, qN, dqN, uN1)
    ends = _Block(
        ca.Function("end_block", [zend, ps], [ca.vertcat(*g), ca.SX(1, 1)]),
        np.concatenate([iq(0), idq(0), iq(N), idq(N), iu(N - 1)])[:, None],
        np.concatenate(rows)[:, None],
    )
    # swing-foot height at knots 1..N-1
    qs = ca.SX.sym("q", 5)
    clear = _Block(
        ca.Function("clear_block", [qs, ps], [bm.point(qs, bm._FOOT_COEFFS)[1], ca.SX(1, 1)]),
        np.stack([iq(k) for k in range(1, N)], axis=1),
        (11 * N + np.arange(1, N))[None, :],
    )
    return [interval, ends, clear]


def _scatter(rows, cols, shape):
    """Global sparsity of local entries (rows[t], cols[t]) and how to sum them into it.

    Returns (sparsity, A): A (nnz x len(rows), 0/1) adds the local nonzeros
    that land on the same global entry.
    """
    rows, cols = np.asarray(rows, int), np.asarray(cols, int)
    keys, inv = np.unique(cols * shape[0] + rows, return_inverse=True)
    sp = ca.Sparsity.triplet(
        shape[0], shape[1], (keys % shape[0]).tolist(), (keys // shape[0]).tolist()
    )
    A = ca.DM(ca.Sparsity.triplet(len(keys), len(rows), inv.tolist(), list(range(len(rows)))), 1.0)
    return sp, A


def nlp_functions(N=N_DEFAULT, redundant=False, epigraph=False):
    """The functions IPOPT calls, assembled from the blocks' exact local derivatives.

    Returns a list of MX Functions named as `casadi.nlpsol` looks them up in
    a compiled library: nlp (x, p) -> (f, g), nlp_f, nlp_g, nlp_grad_f,
    nlp_jac_g, nlp_hess_l (upper triangle of the Hessian of
    lam_f f + lam_g' g) and nlp_grad (gradients of that Lagrangian in x, p).
    """
    blocks = nlp_blocks(N, redundant, epigraph)
    nx = n_vars(N) + (8 * N if epigraph else 0)
    ng = sum(b.rows.size for b in blocks)
    x = ca.MX.sym("x", nx)
    p = ca.MX.sym("p", NP)
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", ng)
    g_parts, g_rows, f = [], [], 0
    jac_nz, jac_r, jac_c = [], [], []
    gf_nz, gf_r = [], []
    hes_nz, hes_r, hes_c = [], [], []
    for b in blocks:
        nz, n = b.idx.shape
        ngb = b.rows.shape[0]
        z, ps = b.fn.sx_in(0), b.fn.sx_in(1)
        g_out, f_out = b.fn(z, ps)
        sigma = ca.SX.sym("sigma")
        lam = ca.SX.sym("lam", ngb)
        name = b.fn.name()
        local = {
            "g": ca.Function(f"{name}_g", [z, ps], [g_out]),
            "jac": ca.Function(f"{name}_jac", [z, ps], [ca.jacobian(g_out, z)]),
            "hess": ca.Function(
                f"{name}_hess",
                [z, ps, sigma, lam],
                [ca.triu(ca.hessian(sigma * f_out + ca.dot(lam, g_out), z)[0])],
            ),
        }
        has_f = f_out.nnz() > 0
        if has_f:
            local["f"] = ca.Function(f"{name}_f", [z, ps], [f_out])
            local["grad"] = ca.Function(f"{name}_grad", [z, ps], [ca.gradient(f_out, z)])
        mapped = {k: (v if n == 1 else v.map(n)) for k, v in local.items()}
        Z = ca.reshape(x[b.idx.ravel(order="F").tolist()], nz, n)
        LAM = ca.reshape(lam_g[b.rows.ravel(order="F").tolist()], ngb, n)
        P = ca.repmat(p, 1, n)
        g_parts.append(ca.vec(mapped["g"](Z, P)))
        g_rows.append(b.rows.ravel(order="F"))
        # the mapped outputs hold the local nonzeros copy after copy, so the
        # global position of each follows from the local pattern and idx / rows
        jr, jc = (np.asarray(v, int) for v in local["jac"].sparsity_out(0).get_triplet())
        jac_nz.append(ca.vec(mapped["jac"](Z, P).nz[:]))
        jac_r.append(b.rows[jr].ravel(order="F"))
        jac_c.append(b.idx[jc].ravel(order="F"))
        if has_f:
            f = f + ca.sum2(mapped["f"](Z, P))
            gr = np.asarray(local["grad"].sparsity_out(0).get_triplet()[0], int)
            gf_nz.append(ca.vec(mapped["grad"](Z, P).nz[:]))
            gf_r.append(b.idx[gr].ravel(order="F"))
        hr, hc = (np.asarray(v, int) for v in local["hess"].sparsity_out(0).get_triplet())
        gi, gj = b.idx[hr].ravel(order="F"), b.idx[hc].ravel(order="F")
        hes_nz.append(ca.vec(mapped["hess"](Z, P, ca.repmat(lam_f, 1, n), LAM).nz[:]))
        hes_r.append(np.minimum(gi, gj))
        hes_c.append(np.maximum(gi, gj))
    order = np.concatenate(g_rows)
    if not np.array_equal(np.sort(order), np.arange(ng)):
        raise RuntimeError("the blocks do not cover every constraint row exactly once")
    g = ca.vertcat(*g_parts)[np.argsort(order).tolist()]
    sp, A = _scatter(np.concatenate(jac_r), np.concatenate(jac_c), (ng, nx))
    jac_g = ca.MX(sp, ca.mtimes(A, ca.vertcat(*jac_nz)))
    sp, A = _scatter(np.concatenate(gf_r), np.zeros(sum(len(r) for r in gf_r), int), (nx, 1))
    grad_f = ca.densify(ca.MX(sp, ca.mtimes(A, ca.vertcat(*gf_nz))))
    sp, A = _scatter(np.concatenate(hes_r), np.concatenate(hes_c), (nx, nx))
    hess_l = ca.MX(sp, ca.mtimes(A, ca.vertcat(*hes_nz)))
    gamma = lam_f * f + ca.dot(lam_g, g)
    xp, xpl = ["x", "p"], ["x", "p", "lam_f", "lam_g"]
    return [
        ca.Function("nlp", [x, p], [f, g], xp, ["f", "g"]),
        ca.Function("nlp_f", [x, p], [f], xp, ["f"]),
        ca.Function("nlp_g", [x, p], [g], xp, ["g"]),
        ca.Function("nlp_grad_f", [x, p], [f, grad_f], xp, ["f", "grad_f_x"]),
        ca.Function("nlp_jac_g", [x, p], [g, jac_g], xp, ["g", "jac_g_x"]),
        ca.Function("nlp_hess_l", [x, p, lam_f, lam_g], [hess_l], xpl, ["triu_hess_gamma_x_x"]),
        ca.Function(
            "nlp_grad",
            [x, p, lam_f, lam_g],
            [f, g, ca.gradient(gamma, x), ca.gradient(gamma, p)],
            xpl,
            ["f", "g", "grad_gamma_x", "grad_gamma_p"],
        ),
    ]


def epigraph_slacks(w, eps2, N=N_DEFAULT, margin=1e-3):
    """Slacks s = sqrt(P^2 + eps2) + margin for a primal w (strictly feasible start)."""
    q, dq, u = unpack(w, N)
    P = np.vstack([(u * dq[:N, :4]).T, (u * dq[1:, :4]).T])  # 8 x N
    return (np.sqrt(P**2 + eps2) + margin).T.ravel()  # column-major of 8 x N


# --------------------------------------------------------------------------
# numpy evaluation of everything (reporting)
# --------------------------------------------------------------------------
_EVAL_CACHE = {}


def _eval_fn(N):
    if N not in _EVAL_CACHE:
        nlp = build_strong(N, redundant=True)
        w, p = nlp["x"], nlp["p"]
        n1 = 5 * (N + 1)
        DQ = ca.reshape(w[n1 : 2 * n1], 5, N + 1)
        U = ca.reshape(w[2 * n1 :], 4, N)
        m = p[0:5]
        M = ca.sum1(m)
        h = p[8] / N
        P1 = U * DQ[:4, :N]
        P2 = U * DQ[:4, 1:]
        cot_abs = ca.sum1(ca.sum2(ca.fabs(P1) + ca.fabs(P2))) / 2 * h / (M * bm.G_ACC * p[9])
        eps2 = p[5]
        cot_reg = (
            ca.sum1(ca.sum2(ca.sqrt(P1**2 + eps2) + ca.sqrt(P2**2 + eps2)))
            / 2
            * h
            / (M * bm.G_ACC * p[9])
        )
        u2 = ca.sumsqr(U) * h
        _EVAL_CACHE[N] = ca.Function("gait_eval", [w, p], [nlp["g"], cot_reg, cot_abs, u2])
    return _EVAL_CACHE[N]


def constraint_groups(N=N_DEFAULT, redundant=True):
    names = [
        ("defects", 10 * N),
        ("normal_force", N + 1),
        ("clearance", N - 1),
        ("foot_end", 2),
        ("periodic", 10),
        ("impulse_y", 1),
        ("lift_vy", 1),
    ]
    if redundant:
        names += [("foot_start_redundant", 2), ("height_ends_redundant", 2)]
    return names


def max_violation(w, masses, N=N_DEFAULT, T=T_DEFAULT, d=D_DEFAULT):
    """Max violation of ALL constraints of docs/formulation.md (redundant ones included).

    Returns a dict: group name -> max violation, and "max" overall.
    """
    g, _, _, _ = _eval_fn(N)(w, params(masses, T=T, d=d))
    g = np.array(g).ravel()
    lbg, ubg = _bounds(N, redundant=True)
    viol = np.maximum(np.maximum(lbg - g, g - ubg), 0.0)
    out, i = {}, 0
    for name, n in constraint_groups(N, True):
        out[name] = float(viol[i : i + n].max())
        i += n
    out["max"] = float(viol.max())
    return out


def cot_values(w, masses, eps2=0.01, N=N_DEFAULT, T=T_DEFAULT, d=D_DEFAULT):
    """(regularised COT with eps2, unregularised COT, sum u^2 h) of a solution."""
    _, c, a, s = _eval_fn(N)(w, params(masses, eps2=eps2, T=T, d=d))
    return float(c), float(a), float(s)


# --------------------------------------------------------------------------
# initial guess
# --------------------------------------------------------------------------
def initial_guess(masses=None, N=N_DEFAULT, T=T_DEFAULT, d=D_DEFAULT, lift=1.0, lean=0.0):
    """Simple interpolated guess (returns w; use `unpack` for arrays).

    Start posture: both legs straight, hip midway between the feet, swing foot
    at (-d, 0); end posture: its mirror with the swing foot at (d, 0). With
    a = asin(d / (2 * leg)) that is q_start = [pi+a, pi-a, 0, 0, lean] and
    q_end = [pi-a, pi+a, 0, 0, lean] (relabel(q_end) = q_start). In between,
    q(s) = (1-s) q_start + s q_end + sin(pi s) * [0, lift/2, 0, -lift, 0]
    (s = t/T): the swing knee flexes by up to `lift` rad (negative = human
    knee flexion for walking in +x) and the swing femur swings forward by
    half of that (tibia trailing), lifting the swing foot by about 10 cm mid-step. Velocities are
    the exact time derivative of this interpolation; torques are zero.
    `masses` is accepted for interface symmetry; the guess does not use it.
    """
    leg = bm.LENGTHS[0] + bm.LENGTHS[2]
    a = np.arcsin(d / (2 * leg))
    qs = np.array([np.pi + a, np.pi - a, 0.0, 0.0, lean])
    qe = np.array([np.pi - a, np.pi + a, 0.0, 0.0, lean])
    bump = np.array([0.0, lift / 2, 0.0, -lift, 0.0])
    t = np.linspace(0.0, T, N + 1)
    s = t / T
    q = (1 - s)[:, None] * qs + s[:, None] * qe + np.sin(np.pi * s)[:, None] * bump
    dq = np.tile((qe - qs) / T, (N + 1, 1)) + (np.pi / T) * np.cos(np.pi * s)[:, None] * bump
    u = np.zeros((N, 4))
    return pack(q, dq, u)


# --------------------------------------------------------------------------
# solvers
# --------------------------------------------------------------------------
#: gcc flags of the compiled library; portable (no -march=native)
CFLAGS = ("-O2", "-fPIC", "-shared")


def generate_c(directory, N=N_DEFAULT, redundant=False, epigraph=False, derivatives="blocks"):
    """Write the NLP library's C source biped_nlp.c into `directory`; returns its path.

    derivatives: "blocks" (`nlp_functions`) or "graph" (CasADi's derivatives
    of the whole `build_strong` graph, as ``nlpsol(...).generate_dependencies``).
    """
    cwd = os.getcwd()
    os.chdir(directory)
    try:
        if derivatives == "blocks":
            cg = ca.CodeGenerator("biped_nlp.c")
            for fn in nlp_functions(N, redundant, epigraph):
                cg.add(fn)
            cg.generate()
        else:
            proto = ca.nlpsol("biped_nlp", "ipopt", build_strong(N, redundant, epigraph))
            proto.generate_dependencies("biped_nlp.c")
    finally:
        os.chdir(cwd)
    return Path(directory) / "biped_nlp.c"


def compiled_library(
    N=N_DEFAULT,
    redundant=False,
    epigraph=False,
    verbose=False,
    derivatives="blocks",
    flags=CFLAGS,
    cache_dir=None,
):
    """Path of the compiled NLP library: C generated by CasADi, compiled once by gcc.

    derivatives="blocks" (default): the functions of `nlp_functions`, each
    block's Jacobian and Hessian formed exactly on its own (about 1.8 MB of C
    for N = 60); "graph": ``nlpsol(...).generate_dependencies``, CasADi's
    derivatives of the whole mapped graph (several MB of C, minutes of gcc).
    The cache key is a hash of the generated C source (which is the
    formulation: model, transcription, derivatives) and the compiler flags,
    so any change of the problem recompiles and nothing else does.
    `cache_dir` (default `CACHE_DIR`) holds the libraries.
    Returns (path, seconds spent generating + compiling; 0 on a cache hit).
    """
    if derivatives not in ("blocks", "graph"):
        raise ValueError(f"derivatives must be 'blocks' or 'graph', got {derivatives!r}")
    cache = Path(CACHE_DIR if cache_dir is None else cache_dir)
    cache.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    flags = list(flags)
    with tempfile.TemporaryDirectory(dir=cache) as tmp:
        csrc = generate_c(tmp, N, redundant, epigraph, derivatives)
        tag = hashlib.sha256(csrc.read_bytes() + " ".join(flags).encode()).hexdigest()[:16]
        so = cache / f"biped_nlp_{tag}.so"
        if so.exists():
            return so, 0.0
        tmp_so = Path(tmp) / "biped_nlp.so"
        subprocess.run(["gcc", *flags, str(csrc), "-o", str(tmp_so), "-lm"], check=True)
        os.replace(tmp_so, so)
    dt = time.perf_counter() - t0
    if verbose:
        print(f"compiled {so.name} in {dt:.1f} s")
    return so, dt


#: the functions IPOPT evaluates in a solve (CasADi keeps call counts and times)
NLP_FUNCTIONS = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l")

#: IPOPT options of the strong build. MUMPS's own row/column scaling is off
#: (IPOPT already scales the NLP, gradient-based): over the five paper sets
#: the continuation then takes fewer iterations, and each factorisation is
#: cheaper (benchmarks/casadi_baseline.py, variant "strong_mumps_scaling",
#: runs the same with IPOPT's default MUMPS scaling)
STRONG_IPOPT = {
    "linear_solver": "mumps",
    "tol": 1e-8,
    "max_iter": 3000,
    "mu_strategy": "monotone",
    "mumps_scaling": 0,
    "mumps_permuting_scaling": 0,
    "print_level": 0,
}
#: IPOPT's default MUMPS scaling, for comparison with `STRONG_IPOPT`
MUMPS_DEFAULT_SCALING = {"mumps_scaling": 77, "mumps_permuting_scaling": 7}
WARM_IPOPT = {
    "warm_start_init_point": "yes",
    "warm_start_bound_push": 1e-8,
    "warm_start_slack_bound_push": 1e-8,
    "warm_start_mult_bound_push": 1e-8,
    "mu_init": 1e-5,
}
#: IPOPT's start barrier for a warm re-solve from a neighbouring optimum (the
#: first stage of `GaitSolver.solve(x0=..., mu_init=RESOLVE_MU_INIT)`), the same
#: as jaxbiped's `WARM_RESOLVE`: set 5's re-solve with the torso 0.5 kg heavier
#: takes IPOPT 4 iterations from it, against 5 from the 1e-5 of the stage
#: continuation
RESOLVE_MU_INIT = 1e-8


@dataclass
class StageResult:
    """One IPOPT call: wall time `time_s` and process CPU time `cpu_s` (s) of the
    call; `calls` maps each NLP function (nlp_f, nlp_g, nlp_grad_f, nlp_jac_g,
    nlp_hess_l) to (calls, CPU s, wall s) inside it, from CasADi's statistics."""

    name: str
    eps2: float
    status: str
    success: bool
    iters: int
    time_s: float
    objective: float
    cpu_s: float = float("nan")
    calls: dict = field(default_factory=dict)
    #: IPOPT's iteration table (CasADi's ``stats()["iterations"]``: obj, inf_pr,
    #: inf_du, mu, d_norm, regularization_size, alpha_pr, alpha_du, one list each)
    table: dict = field(default_factory=dict, repr=False)


@dataclass
class GaitSolution:
    """A solved gait: w (the 850 numbers), the solver's internal x and multipliers."""

    w: np.ndarray
    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    masses: np.ndarray
    stages: list = field(default_factory=list)
    cot_reg: float = np.nan
    cot_abs: float = np.nan
    violation: dict = field(default_factory=dict)
    setup_s: float = 0.0

    @property
    def success(self):
        """The last IPOPT call converged (the returned point solves the final problem)."""
        return bool(self.stages) and self.stages[-1].success

    @property
    def iters(self):
        return sum(s.iters for s in self.stages)

    @property
    def solve_time(self):
        return sum(s.time_s for s in self.stages)

    def arrays(self, N=N_DEFAULT, T=T_DEFAULT):
        q, dq, u = unpack(self.w, N)
        return {"t": np.linspace(0, T, N + 1), "q": q, "dq": dq, "u": u}


#: continuation stages: (name, eps2, w_cot, w_u2). The weights are the
#: objective scaling: the u^2 stage is O(1), the COT stages 1000 * COT ~ O(50).
#: eps2 goes down by ~3x per stage: with 1 -> 0.1 -> 0.01 set 4 stalls at
#: eps2 = 0.1 (Maximum_Iterations_Exceeded); with the 3x ladder all five sets
#: converge and the later stages take 7-300 iterations.
DEFAULT_STAGES = (
    ("u2", 1.0, 0.0, 1e-3),
    ("cot_eps2=1", 1.0, 1000.0, 0.0),
    ("cot_eps2=0.3", 0.3, 1000.0, 0.0),
    ("cot_eps2=0.1", 0.1, 1000.0, 0.0),
    ("cot_eps2=0.03", 0.03, 1000.0, 0.0),
    ("cot_eps2=0.01", 0.01, 1000.0, 0.0),
)


class GaitSolver:
    """IPOPT on the gait NLP (naive or strong build), with continuation.

    **Arguments:**
    - variant: "naive" (plain MX, casadi.solve, no codegen, IPOPT defaults) or
      "strong" (per-block exact derivatives, compiled C, `STRONG_IPOPT`).
    - epigraph: strong only; slack form of the regularised |P| (exact).
    - redundant: append the two redundant constraints of docs/formulation.md.
    - ipopt_options: overrides of the IPOPT options.
    - max_wall_time: IPOPT wall-time limit per stage (s).
    - derivatives: strong only; "blocks" (per-block exact derivatives, the
      default) or "graph" (CasADi's derivatives of the whole mapped graph,
      kept for comparison); see `compiled_library`.
    """

    def __init__(
        self,
        variant="strong",
        N=N_DEFAULT,
        redundant=False,
        epigraph=False,
        ipopt_options=None,
        max_wall_time=None,
        derivatives="blocks",
    ):
        if variant not in ("naive", "strong"):
            raise ValueError(f"variant must be 'naive' or 'strong', got {variant!r}")
        self.variant = variant
        self.N = N
        self.redundant = redundant
        self.epigraph = bool(epigraph) and variant == "strong"
        lbg, ubg = _bounds(N, redundant)
        nx = n_vars(N)
        self.lbx = np.full(nx, -np.inf)
        self.ubx = np.full(nx, np.inf)
        if self.epigraph:
            lbg = np.concatenate([lbg, np.zeros(8 * N)])
            ubg = np.concatenate([ubg, np.full(8 * N, np.inf)])
            self.lbx = np.concatenate([self.lbx, np.zeros(8 * N)])
            self.ubx = np.concatenate([self.ubx, np.full(8 * N, np.inf)])
        self.lbg, self.ubg = lbg, ubg
        t0 = time.perf_counter()
        if variant == "strong":
            so, self.compile_s = compiled_library(
                N, redundant, self.epigraph, derivatives=derivatives
            )
            self.source = str(so)
            self.base = dict(STRONG_IPOPT)
        else:
            self.source = build_naive(N, redundant)
            self.compile_s = 0.0
            self.base = {"print_level": 0}  # IPOPT defaults otherwise (MUMPS, tol 1e-8)
        if max_wall_time is not None:
            self.base["max_wall_time"] = float(max_wall_time)
        if ipopt_options:
            self.base.update(ipopt_options)
        self._solvers = {}
        self._solver(False)  # creating the solver is setup, not solve time
        self.setup_s = time.perf_counter() - t0

    def __getstate__(self):
        # the IPOPT instances are rebuilt on demand from the compiled library's path
        state = self.__dict__.copy()
        state["_solvers"] = {}
        return state

    def _solver(self, warm, mu_init=None):
        key = (warm, mu_init if warm else None)
        if key not in self._solvers:
            ip = dict(self.base)
            if warm:
                ip.update(
                    {
                        k: v
                        for k, v in WARM_IPOPT.items()
                        if k not in self.base or k == "warm_start_init_point"
                    }
                )
                if mu_init is not None:
                    ip["mu_init"] = float(mu_init)
            opts = {"ipopt": ip, "print_time": False}
            self._solvers[key] = ca.nlpsol(
                f"{self.variant}_{int(warm)}", "ipopt", self.source, opts
            )
        return self._solvers[key]

    def to_x(self, w, eps2):
        """Internal x from the 850 numbers (slacks, if any, strictly feasible)."""
        w = np.asarray(w, float).ravel()
        return np.concatenate([w, epigraph_slacks(w, eps2, self.N)]) if self.epigraph else w

    def solve_stage(
        self,
        x0,
        masses,
        eps2,
        w_cot,
        w_u2,
        lam_x0=None,
        lam_g0=None,
        T=T_DEFAULT,
        d=D_DEFAULT,
        mu_init=None,
    ):
        """One IPOPT call from internal x0; warm (primal-dual) when lam_g0 is given,
        then from barrier `mu_init` (None: WARM_IPOPT's)."""
        warm = lam_g0 is not None
        S = self._solver(warm, mu_init)
        if self.epigraph:  # keep the slacks strictly feasible for this eps2
            x0 = np.asarray(x0, float).copy()
            nx = n_vars(self.N)
            x0[nx:] = np.maximum(x0[nx:], epigraph_slacks(x0[:nx], eps2, self.N, margin=0.0) + 1e-6)
        args = dict(
            x0=x0,
            p=params(masses, eps2, w_cot, w_u2, T, d),
            lbg=self.lbg,
            ubg=self.ubg,
            lbx=self.lbx,
            ubx=self.ubx,
        )
        if warm:
            args.update(lam_x0=lam_x0, lam_g0=lam_g0)
        t0 = time.perf_counter()
        r = S(**args)
        dt = time.perf_counter() - t0
        return r, S.stats(), dt

    def _stage(self, sol, name, x, lx, lg, masses, eps2, w_cot, w_u2, T, d, mu_init=None):
        c0 = time.process_time()
        r, st, dt = self.solve_stage(x, masses, eps2, w_cot, w_u2, lx, lg, T, d, mu_init)
        cpu = time.process_time() - c0
        # only a full convergence counts: IPOPT's "Solved_To_Acceptable_Level" has a
        # dual-infeasibility tolerance of 1e10 and is not an optimum
        ok = st["return_status"] == "Solve_Succeeded"
        calls = {
            fn: (
                int(st.get(f"n_call_{fn}", 0)),
                st.get(f"t_proc_{fn}", 0.0),
                st.get(f"t_wall_{fn}", 0.0),
            )
            for fn in NLP_FUNCTIONS
        }
        sol.stages.append(
            StageResult(
                name,
                eps2,
                st["return_status"],
                ok,
                int(st["iter_count"]),
                dt,
                float(r["f"]),
                cpu,
                calls,
                dict(st.get("iterations", {})),
            )
        )
        return (*(np.array(r[a]).ravel() for a in ("x", "lam_x", "lam_g")), ok)

    def solve(
        self,
        masses,
        w0=None,
        stages=DEFAULT_STAGES,
        x0=None,
        lam_x0=None,
        lam_g0=None,
        refine=2,
        T=T_DEFAULT,
        d=D_DEFAULT,
        mu_init=None,
    ):
        """Run the continuation; stage j > 0 warm-starts primal and dual from stage j-1.

        Start from `x0` (internal, with multipliers `lam_x0`, `lam_g0`: a warm
        re-solve), else from `w0` (850 numbers), else from `initial_guess`.
        A failed COT stage is retried through intermediate eps2 (`refine` times).
        Every IPOPT call, retries included, is in ``sol.stages``; the solution
        counts as successful when the last call succeeded. `mu_init` is the
        start barrier of a warm re-solve's first stage (None: WARM_IPOPT's).
        """
        masses = np.asarray(masses, float)
        if masses.shape != (5,) or not np.all(np.isfinite(masses)) or np.any(masses <= 0):
            raise ValueError(f"masses must be 5 positive numbers (kg), got {masses.tolist()}")
        if x0 is None:
            if w0 is None:
                w = initial_guess(masses, self.N, T, d)
            else:
                w = np.asarray(w0, float).ravel()
                if w.shape != (n_vars(self.N),) or not np.all(np.isfinite(w)):
                    raise ValueError(
                        f"w0 must hold {n_vars(self.N)} finite numbers (pack(q, dq, u)), "
                        f"got {w.size}"
                    )
            x = self.to_x(w, stages[0][1] if stages else 0.01)
        else:
            x = np.asarray(x0, float)
        lx, lg = lam_x0, lam_g0
        sol = GaitSolution(
            w=x[: n_vars(self.N)], x=x, lam_x=None, lam_g=None, masses=masses, setup_s=self.setup_s
        )
        prev_eps2 = None
        first_mu = mu_init if x0 is not None else None
        for name, eps2, w_cot, w_u2 in stages:
            x_in, lx_in, lg_in = x, lx, lg
            x, lx, lg, ok = self._stage(
                sol, name, x, lx, lg, masses, eps2, w_cot, w_u2, T, d, first_mu
            )
            first_mu = None
            # fallback: a COT stage that fails is retried from the last good point
            # through an intermediate eps2 (geometric mean), up to `refine` times
            tries = 0
            while (
                not ok
                and tries < refine
                and prev_eps2 is not None
                and w_cot > 0
                and eps2 < prev_eps2
            ):
                tries += 1
                mid = float(np.sqrt(prev_eps2 * eps2))
                xm, lxm, lgm, okm = self._stage(
                    sol,
                    f"{name}/retry_mid{mid:.3g}",
                    x_in,
                    lx_in,
                    lg_in,
                    masses,
                    mid,
                    w_cot,
                    w_u2,
                    T,
                    d,
                )
                if not okm:
                    break
                x, lx, lg, ok = self._stage(
                    sol, f"{name}/retry", xm, lxm, lgm, masses, eps2, w_cot, w_u2, T, d
                )
                prev_eps2, x_in, lx_in, lg_in = mid, xm, lxm, lgm
            prev_eps2 = eps2 if w_cot > 0 else None
        sol.x, sol.lam_x, sol.lam_g = x, lx, lg
        sol.w = x[: n_vars(self.N)].copy()
        sol.cot_reg, sol.cot_abs, _ = cot_values(sol.w, masses, 0.01, self.N, T, d)
        sol.violation = max_violation(sol.w, masses, self.N, T, d)
        return sol


def solve_from(solver, masses, q, dq, u, **kwargs):
    """`solver.solve` from the trajectory q (N+1, 5), dq (N+1, 5), u (N, 4).

    The arrays (rad, rad/s, N m, knot k at t = k T / N) are checked
    (ValueError naming the field) and packed into w0; `kwargs` go to
    `GaitSolver.solve` (stages, refine, T, d). Returns the `GaitSolution`.
    """
    q, dq, u = check_trajectory(q, dq, u, solver.N)
    return solver.solve(masses, w0=pack(q, dq, u), **kwargs)


def save_npz(path, sol, N=N_DEFAULT, T=T_DEFAULT):
    """Write t, q, dq, u, cot (regularised), cot_unregularised, masses, and the solver's x, lam_x, lam_g."""
    arr = sol.arrays(N, T)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    np.savez(
        path,
        **arr,
        cot=sol.cot_reg,
        cot_unregularised=sol.cot_abs,
        masses=sol.masses,
        x=sol.x,
        lam_x=sol.lam_x,
        lam_g=sol.lam_g,
    )


def load_npz(path):
    """(w, dict of arrays) from a solution file."""
    z = dict(np.load(path))
    return pack(z["q"], z["dq"], z["u"]), z
