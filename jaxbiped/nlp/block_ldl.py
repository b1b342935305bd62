"""Unreduced block LDL^T of the structured KKT system, with exact inertia.

`BlockLDLKKTSolver` factors the same system as
`structured.StructuredKKTSolver`, from the same `StructuredJacobian` and
`StructuredHessian`, without condensing the equality rows into the x-space
matrix: no ``J^T J / delta_c`` term, so a tiny ``delta_c`` does not swamp the
Hessian along the constraints' null space (docs/solver.md, "Near-feasible
stalls and the GMRES solve"), and no Krylov solver is needed to repair it::

    from jaxbiped.nlp.block_ldl import BlockLDLKKTSolver
    opts = SolverOptions(derivatives=StructuredDerivatives(S),
                         kkt_solver=BlockLDLKKTSolver())

The ordering
------------
The slacks and the inequality rows are eliminated first, as in the condensed
solver (their pivots ``w_i = sigma_s,i + delta_w > 0`` and ``-(delta_c +
d_i^2 / w_i) < 0`` are exact: one positive and one negative eigenvalue each),
which leaves ``C = H + diag(sigma_x) + delta_w I + J_in^T E J_in`` beside the
equality rows.  Each chain block ``k`` then holds its variables ``V_k`` and
the equality rows of its row block that can be paired with them: a maximum
matching of the rows to ``V_k`` on the Jacobian's pattern keeps a set whose
own-block Jacobian ``A_k`` can have full row rank.  The rows left over (on
the gait: those of the first knot, whose states are border variables, and the
extra rows of the last) join the border with the border variables.  In the
order ``(V_0, y_0), (V_1, y_1), ..., border`` the matrix is block-tridiagonal
with an arrow, and the coupling of block ``k`` to block ``k + 1`` touches
only ``V_{k+1}``: the rows of block ``k + 1`` do not reach ``V_k``.  So the
Schur complements change only the ``C`` part of each pivot::

    P_k = [[C_k - (Schur terms),  A_k^T      ],
           [A_k,                  -delta_c I]].

Each pivot is factored in the null-space basis of ``A_k`` (``A_k^T = Q
[R_1; 0]``, computed once for all blocks since ``A_k`` never changes): with
``M = Q^T C_k Q``, the range part ``[[M_aa, R_1], [R_1^T, -delta_c I]]`` has
inertia ``(r_k, r_k)`` iff ``G = delta_c M_aa + R_1 R_1^T`` is positive
definite (Cholesky), and the remaining null-space block is ``S_z = M_zz -
delta_c M_za G^-1 M_az``, the reduced Hessian, formed without any
``1/delta_c``.  Its eigenvalues (``b_k - r_k`` of them, 4 per knot on the
gait) count the pivot's negative and zero eigenvalues; the border's Schur
complement, small and dense, is counted the same way.  By Sylvester's law the
counts add up to the inertia of the whole system, so `factor`'s flag is exact
(as far as a zero eigenvalue can be told from round-off: one within
``zero_tol`` times the block's largest entry counts as zero) and `inertia`
returns the three counts.  ``G`` and ``S_z`` go by their Cholesky factors
where they are positive definite, the usual case, and by their eigenvalues
otherwise, so a block with an extra negative eigenvalue that another block
makes up for is still counted right.

The work that does not depend on ``delta_w`` (the bases ``Q``, the rotated
Hessian and Jacobian blocks) is done in `prepare`, once for all the tries
of the inertia correction; `factor_prepared` does the rest.

``solve`` applies iterative refinement on the unreduced system (the
condensed solver's, `structured.refined_unreduced_solve`).  Cost per
factorisation ``O(K (p^3 + p^2 (b + n_T)))`` with ``p = b + r`` the pivot
size and ``n_T`` the border's size (variables plus rows), in one ``K``-step
scan.
"""

from __future__ import annotations

import numbers

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.scipy.linalg import cho_solve, solve_triangular

from ._scope import part
from ._structured_pattern import BlockStructure
from .linalg import AbstractKKTSolver, _dense_w, _refined
from .structured import (
    StructuredHessian,
    _rows_from_blocks,
    _rows_to_blocks,
    _shift_up,
    _tables,
    _x_to_blocks,
    condensed_blocks,
    refined_unreduced_solve,
)

__all__ = ["BlockLDLKKTSolver", "DenseLDLKKTSolver", "row_partition"]


# --------------------------------------------------------------------------
# Which equality rows stay in their chain block (numpy, once per structure).
# --------------------------------------------------------------------------
def _max_matching(pattern):
    """Rows of a maximum matching of the boolean ``pattern (rows, cols)``
    (augmenting paths; rows tried in order, so earlier rows are preferred)."""
    nr, nc = pattern.shape
    col_row = -np.ones(nc, np.int64)

    def augment(r, seen):
        for c in np.flatnonzero(pattern[r]):
            if not seen[c]:
                seen[c] = True
                if col_row[c] < 0 or augment(col_row[c], seen):
                    col_row[c] = r
                    return True
        return False

    for r in range(nr):
        augment(r, np.zeros(nc, bool))
    return np.sort(col_row[col_row >= 0])


class _Partition:
    """Static tables of one structure: kept row slots, border rows, padding."""

    def __init__(self, S: BlockStructure):
        n, me, K, R, b = S.n, S.m_eq, S.nblocks, S.rsize, S.bsize
        ri, vi = S.row_idx, S.var_idx
        keep, border = [], []
        for k in range(K):
            slots = np.flatnonzero(ri[k] < me)
            cols = vi[k][vi[k] < n]
            if slots.size and cols.size:
                own = S.jac_pattern[np.ix_(ri[k][slots], cols)]
                kept = slots[_max_matching(own)]
            else:
                kept = slots[:0]
            keep.append(kept)
            kept_set = set(kept.tolist())
            border += [(k, r) for r in slots if r not in kept_set]
        rk = max(1, max(len(kk) for kk in keep))
        nvars = (vi < n).sum(axis=1)
        # each padding row slot pairs with a padding variable slot (an
        # identity pair, decoupled from the rest); blocks are widened to
        # ``bw`` variable slots where there are too few
        bw = max(b, max(int(nvars[k]) + rk - len(keep[k]) for k in range(K)))
        self.rk, self.bw = rk, bw
        self.keep_slot = np.full((K, rk), R, np.int64)  # R: the zero pad row
        self.pad_A = np.zeros((K, rk, bw))
        for k in range(K):
            kk = keep[k]
            self.keep_slot[k, : len(kk)] = kk
            pad_cols = np.concatenate([np.flatnonzero(vi[k] >= n), np.arange(b, bw)])
            for j, r in enumerate(range(len(kk), rk)):
                self.pad_A[k, r, pad_cols[j]] = 1.0
        self.n_pad_rows = int(sum(rk - len(kk) for kk in keep))
        self.border_block = np.array([k for k, _ in border], np.int64)
        self.border_slot = np.array([r for _, r in border], np.int64)
        self.border_rows = (
            ri[self.border_block, self.border_slot] if border else np.zeros(0, np.int64)
        )
        # the inequality row slots of each block (R: the zero pad row)
        ineq = [np.flatnonzero((ri[k] >= me) & (ri[k] < S.m)) for k in range(K)]
        self.ineq_slot = np.full((K, max(1, max(len(i) for i in ineq))), R, np.int64)
        for k, i in enumerate(ineq):
            self.ineq_slot[k, : len(i)] = i


_PARTITIONS = {}


def _partition(S: BlockStructure) -> _Partition:
    hit = _PARTITIONS.get(id(S))
    if hit is not None and hit[0] is S:
        return hit[1]
    p = _Partition(S)
    _PARTITIONS[id(S)] = (S, p)
    return p


def row_partition(S: BlockStructure):
    """``(kept, border_rows)``: for each chain block the equality rows (indices
    into ``eq``) that `BlockLDLKKTSolver` keeps in it, and the rows it moves
    to the border (numpy index arrays)."""
    p = _partition(S)
    ri = np.concatenate([S.row_idx, np.full((S.nblocks, 1), S.m)], axis=1)
    kept = [r[r < S.m_eq] for r in np.take_along_axis(ri, p.keep_slot, axis=1)]
    return kept, p.border_rows.copy()


# --------------------------------------------------------------------------
# One pivot in the null-space basis of its rows.
# --------------------------------------------------------------------------
def _stacked_inverse(R1, dc):
    """``(R1^T R1 + dc^2 I)^-1`` from a QR factorisation of ``[R1; dc I]``:
    never forms ``R1^T R1``, whose round-off (``eps |R1|^2``) would swamp
    ``dc^2`` where ``R1`` loses rank."""
    rk = R1.shape[-1]
    eye = jnp.eye(rk, dtype=R1.dtype)
    Rt = jnp.linalg.qr(
        jnp.concatenate([R1, jnp.broadcast_to(dc * eye, R1.shape)], axis=-2), mode="r"
    )
    Rinv = solve_triangular(Rt, jnp.broadcast_to(eye, Rt.shape), lower=False)
    return Rinv @ jnp.swapaxes(Rinv, -1, -2), jnp.all(jnp.isfinite(Rinv))


def _sym_inverse(A, zero_tol):
    """Inverse of a symmetric matrix, with its counts of negative and zero
    eigenvalues (``|lambda| <= zero_tol * max(1, max |A_ij|)``; their inverse
    is replaced by 1).  By its Cholesky factor where it is positive definite
    beyond that tolerance (the usual case), else by its eigenvalues."""
    A = 0.5 * (A + A.T)
    tol = zero_tol * jnp.maximum(jnp.max(jnp.abs(A)), 1.0)
    L = jnp.linalg.cholesky(A)
    eye = jnp.eye(A.shape[0], dtype=A.dtype)

    def by_cholesky():
        return cho_solve((L, True), eye), jnp.asarray(0), jnp.asarray(0)

    def by_eigenvalues():
        lam, V = jnp.linalg.eigh(A)
        small = jnp.abs(lam) <= tol
        inv = (V / jnp.where(small, 1.0, lam)) @ V.T
        return inv, jnp.sum((lam < 0) & ~small), jnp.sum(small)

    definite = jnp.all(jnp.isfinite(L)) & (jnp.min(jnp.diag(L)) ** 2 > tol)
    return lax.cond(definite, by_cholesky, by_eigenvalues)


def _pivot_inverse(M, R1, Ny, dc, zero_tol):
    """``P^{-1}`` of one pivot in its rotated coordinates, ``P = [[M, [R1;
    0]], [[R1^T, 0], -dc I]]`` over ``(a, z, y)`` (``M (bw, bw)``, ``R1 (rk,
    rk)``, ``Ny = (R1^T R1 + dc^2 I)^-1``), and its counts of negative and
    zero eigenvalues beyond the ``rk`` negative ones of its range block.

    The range block ``T = [[M_aa, R1], [R1^T, -dc I]]`` has inverse
    ``[[dc G^-1, G^-1 R1], [R1^T G^-1, T_yy]]`` with ``G = dc M_aa + R1 R1^T``
    and inertia ``(0, rk, 0) + inertia(G / dc)``; ``T_yy`` comes from the two
    equations it satisfies, ``R1 T_yy = -M_aa G^-1 R1`` and ``dc T_yy = R1^T
    G^-1 R1 - I``, by their normal equations (no ``1/dc``).  The
    null-space block is its Schur complement ``S_z = M_zz - dc M_za G^-1
    M_az``."""
    rk = R1.shape[0]
    nz = M.shape[0] - rk
    M = 0.5 * (M + M.T)
    Maa, Maz, Mzz = M[:rk, :rk], M[:rk, rk:], M[rk:, rk:]
    eye = jnp.eye(rk, dtype=M.dtype)
    Ginv, neg, zero = _sym_inverse(dc * Maa + R1 @ R1.T, zero_tol)
    Tay = Ginv @ R1
    Tyy = -Ny @ (R1.T @ ((Maa - dc * eye) @ Tay) + dc * eye)
    Tinv = jnp.block([[dc * Ginv, Tay], [Tay.T, 0.5 * (Tyy + Tyy.T)]])  # over (a, y)
    if nz == 0:  # the kept rows fill the block
        return Tinv, neg, zero
    U = Tinv[:, :rk] @ Maz  # T^-1 [M_az; 0]
    Szinv, nneg, nzero = _sym_inverse(Mzz - Maz.T @ U[:rk], zero_tol)
    V = U @ Szinv
    AY = Tinv + V @ U.T
    inv = jnp.block(
        [
            [AY[:rk, :rk], -V[:rk], AY[:rk, rk:]],
            [-V[:rk].T, Szinv, -V[rk:].T],
            [AY[rk:, :rk], -V[rk:], AY[rk:, rk:]],
        ]
    )
    return inv, neg + nneg, zero + nzero


class _UnreducedLDL(AbstractKKTSolver):
    """What the block and dense LDL^T share: fields' checks, `factor` as
    `prepare` then `factor_prepared`, and the inertia counts."""

    def __check_init__(self):
        steps = self.refinement_steps
        if not (isinstance(steps, numbers.Integral) and not isinstance(steps, bool) and steps >= 0):
            raise ValueError(f"refinement_steps must be a non-negative integer, got {steps!r}")
        for name in ("refinement_tol", "zero_tol"):
            v = getattr(self, name, 0.0)
            if not (isinstance(v, numbers.Real) and not isinstance(v, bool) and v >= 0):
                raise ValueError(f"{name} must be >= 0, got {v!r}")

    def factor(self, H, J, sigma, delta_w, delta_c):
        return self.factor_prepared(self.prepare(H, J, sigma, delta_c), delta_w)

    def inertia(self, fac):
        """``(positive, negative, zero)`` eigenvalue counts of the factored
        system over ``(x, s, y)`` (int array ``(3,)``); all -1 where they are
        unknown (the block solver: a kept row set without a factor of
        ``R1^T R1 + delta_c^2 I``, or a slack pivot that is not positive)."""
        return fac["inertia"]


class BlockLDLKKTSolver(_UnreducedLDL):
    """Unreduced block LDL^T of the structured KKT system, with exact inertia
    (module docstring), and iterative refinement on the unreduced system.
    Consumes `StructuredJacobian` / `StructuredHessian`."""

    refinement_steps: int = eqx.field(default=3, static=True)
    #: refinement stops once the unreduced residual's largest entry is at most
    #: this times the right-hand side's (after at least one step)
    refinement_tol: float = eqx.field(default=1e-12, static=True)
    #: an eigenvalue of a pivot's reduced block (or of the border) within
    #: this times the block's largest entry counts as zero: singular system
    zero_tol: float = eqx.field(default=1e-13, static=True)

    @part("kkt_factor")
    def prepare(self, H, J, sigma, delta_c):
        """Everything that does not change with ``delta_w``: the kept rows'
        basis ``Q`` of each block (``A^T = Q [R1; 0]``), and the Hessian,
        the diagonal and the Jacobian blocks rotated into it."""
        S = J.structure
        n, K, b, nB = S.n, S.nblocks, S.bsize, S.nborder
        t, u = _tables(S), _partition(S)
        rk, rB, bw = u.rk, u.border_rows.shape[0], u.bw
        dt = J.Ja.dtype
        dc = jnp.asarray(delta_c, dt)
        sigma = jnp.asarray(sigma, dt)
        if H is None:
            H = StructuredHessian(
                jnp.zeros((K, b, b), dt),
                jnp.zeros((K, b, b), dt),
                jnp.zeros((K, b, nB), dt),
                jnp.zeros((nB, nB), dt),
                S,
            )
        sx_b, sx_B = _x_to_blocks(S, sigma[:n])
        # widened blocks: padding and extra variable slots are decoupled, C = 1
        pad = jnp.asarray(np.pad(t["var_pad"], [(0, 0), (0, bw - b)], constant_values=True))
        sq, col = [(0, 0), (0, bw - b), (0, bw - b)], [(0, 0), (0, 0), (0, bw - b)]
        # (delta_w is added on the padding slots too: they stay decoupled and
        # positive, and their rotated diagonal is then delta_w I)
        base = jnp.pad(H.Hd, sq) + jax.vmap(jnp.diag)(
            jnp.where(pad, 1.0, jnp.pad(sx_b, [(0, 0), (0, bw - b)]))
        )
        Ja, Jb = jnp.pad(J.Ja, col), jnp.pad(J.Jb, col)

        def kept(X, slots=u.keep_slot):
            Xp = jnp.concatenate([X, jnp.zeros_like(X[:, :1])], axis=1)
            return jnp.take_along_axis(Xp, slots[:, :, None], axis=1)

        A = kept(Ja) + jnp.asarray(u.pad_A, dt)  # (K, rk, bw)
        ia, ib, cols = u.border_block, u.border_slot, np.arange(rB)
        Jr = (  # the border rows on the chain blocks (rB, bw) each
            jnp.zeros((K, rB, bw), dt)
            .at[ia, cols]
            .add(Ja[ia, ib])
            .at[ia + 1, cols]
            .add(Jb[ia, ib], mode="drop")
        )
        Q, Rh = jnp.linalg.qr(jnp.swapaxes(A, 1, 2), mode="complete")
        Qn = _shift_up(Q)
        eye_r = jnp.eye(rk, dtype=dt)
        R1 = Rh[:, :rk, :]
        Ny, ly_ok = _stacked_inverse(R1, dc)

        def rot(X, Qr=Q, Qc=Q):
            return jnp.einsum("kji,kjl,klm->kim", Qr, X, Qc)

        return dict(
            H=H,
            J=J,
            sigma=sigma,
            dc=dc,
            ly_ok=ly_ok,
            Q=Q,
            R1=R1,
            Ny=jnp.where(ly_ok, Ny, eye_r),
            Md=rot(base),
            Mo=rot(jnp.pad(H.Ho, sq), Q, Qn),
            MB=jnp.einsum("kji,kjl->kil", Q, jnp.pad(H.HB, [(0, 0), (0, bw - b), (0, 0)])),
            # the inequality rows only: the equality rows are not condensed
            Ja=jnp.einsum("krj,kjl->krl", kept(Ja, u.ineq_slot), Q),
            Jb=jnp.einsum("krj,kjl->krl", kept(Jb, u.ineq_slot), Qn),
            JB=kept(J.JB, u.ineq_slot),
            An=jnp.einsum("krj,kjl->krl", kept(Jb), Qn),
            AB=kept(J.JB),
            Jr=jnp.einsum("kji,krj->kir", Q, Jr),
            JrB=J.JB[ia, ib],
            CBB=H.HBB + jnp.diag(sx_B),
        )

    @part("kkt_factor")
    def factor_prepared(self, prep, delta_w):
        J = prep["J"]
        S = J.structure
        n, me, K, nB = S.n, S.m_eq, S.nblocks, S.nborder
        t, u = _tables(S), _partition(S)
        rk, rB, bw = u.rk, u.border_rows.shape[0], u.bw
        nT = nB + rB
        dt = J.Ja.dtype
        dw = jnp.asarray(delta_w, dt)
        dc, sigma = prep["dc"], prep["sigma"]
        ineq = t["row_ineq"]
        d = J.d
        w = jnp.concatenate([jnp.ones(me, dt), sigma[n:] + dw])  # slack diagonal (1: placeholder)
        den = dc * w + d * d
        slack_ok = jnp.all(jnp.where(ineq, (w > 0) & (den > 0), True))
        # the inequality rows condensed (E = 0 on equality rows), in each
        # block's rotated basis
        e = jnp.where(ineq, w / jnp.where(den > 0, den, 1.0), 0.0)
        eb = jnp.concatenate([_rows_to_blocks(S, e), jnp.zeros((K, 1), dt)], axis=1)
        eb = jnp.take_along_axis(eb, u.ineq_slot, axis=1)[..., None]
        Md, Mo, MB, CBB = condensed_blocks(
            prep["Md"] + dw * jnp.eye(bw, dtype=dt),
            prep["Mo"],
            prep["MB"],
            prep["CBB"] + dw * jnp.eye(nB, dtype=dt),
            prep["Ja"],
            prep["Jb"],
            prep["JB"],
            eb,
        )
        # block k's couplings: to V_{k+1} (p, bw) and to the border (p, nT)
        Bc = jnp.concatenate([Mo, prep["An"]], axis=1)
        Wc = jnp.concatenate(
            [
                jnp.concatenate([MB, prep["Jr"]], axis=2),
                jnp.concatenate([prep["AB"], jnp.zeros((K, rk, rB), dt)], axis=2),
            ],
            axis=1,
        )
        ztol = self.zero_tol

        def step(carry, inp):
            Sv, Sw = carry
            Mk, R1k, Nyk, Bk, Wk = inp
            Wt = Wk.at[:bw].add(-Sw)
            Pinv, neg, zero = _pivot_inverse(Mk - Sv, R1k, Nyk, dc, ztol)
            F = jnp.concatenate([Bk, Wt], axis=1)
            G = F.T @ (Pinv @ F)  # [B, W]^T P^-1 [B, W]
            return (G[:bw, :bw], G[:bw, bw:]), (Pinv, Wt, G[bw:, bw:], neg, zero)

        init = (jnp.zeros((bw, bw), dt), jnp.zeros((bw, nT), dt))
        _, (Pinv, Wt, dSB, negs, zeros) = lax.scan(step, init, (Md, prep["R1"], prep["Ny"], Bc, Wc))
        JrB = prep["JrB"]
        SB = jnp.block([[CBB, JrB.T], [JrB, -dc * jnp.eye(rB, dtype=dt)]]) - jnp.sum(dSB, axis=0)
        if nT:
            SBinv, negB, zeroB = _sym_inverse(SB, ztol)
        else:
            SBinv, negB, zeroB = SB, jnp.asarray(0), jnp.asarray(0)
        # each chain pivot holds rk multipliers (kept rows and padding rows),
        # each with a negative eigenvalue of its range block; the kept, border
        # and padding rows together are the negative eigenvalues to find
        neg = jnp.sum(negs) + K * rk + negB
        zero = jnp.sum(zeros) + zeroB
        known = prep["ly_ok"] & slack_ok
        ok = known & (zero == 0) & (neg == me + u.n_pad_rows)

        def fix(a):  # keep the pytree finite so a failed factor never poisons selects
            return jnp.where(jnp.isfinite(a), a, 0.0)

        wx_b, wx_B = _x_to_blocks(S, sigma[:n] + dw)
        fac = dict(
            Pinv=fix(Pinv),
            Wt=fix(Wt),
            SBinv=fix(SBinv),
            Bc=Bc,
            Q=prep["Q"],
            J=J,
            H=prep["H"],
            wx_b=jnp.where(t["var_pad"], 1.0, wx_b),
            wx_B=wx_B,
            w=w,
            e=e,
            dc=dc,
            # (positive, negative, zero) over (x, s, y), -1 when unknown: the
            # padding pairs are taken out, each inequality row's slack pair
            # adds one of each
            inertia=jnp.where(
                known,
                jnp.stack(
                    [S.n + S.m + u.n_pad_rows - neg - zero, neg - u.n_pad_rows + S.m_in, zero]
                ),
                -1,
            ),
        )
        return fac, ok

    @part("kkt_solve")
    def solve(self, fac, r_x, r_c):
        return refined_unreduced_solve(
            fac, r_x, r_c, self.refinement_steps, self.refinement_tol, self._reduced_solve
        )

    @part("condensed_solve")
    def _reduced_solve(self, fac, S, rxb, rxB, rs, rc):
        J, w, e = fac["J"], fac["w"], fac["e"]
        u = _partition(S)
        K, b, nB, bw = S.nblocks, S.bsize, S.nborder, u.bw
        ineq = _tables(S)["row_ineq"]
        d = J.d
        # inequality rows: dy_i = e_i (J_i dx - rc_i + d_i rs_i / w_i)
        gi = jnp.where(ineq, e * (d * rs / w - rc), 0.0)
        gb, gB = J.x_rmatvec(_rows_to_blocks(S, gi))
        fxb, fxB = rxb - gb, rxB - gB
        rcb = jnp.concatenate([_rows_to_blocks(S, rc), jnp.zeros((K, 1), rc.dtype)], axis=1)
        fy = jnp.take_along_axis(rcb, u.keep_slot, axis=1)  # pads: 0
        fxb = jnp.einsum("kji,kj->ki", fac["Q"], jnp.pad(fxb, [(0, 0), (0, bw - b)]))
        f = jnp.concatenate([fxb, fy], axis=1)  # (K, p), rotated
        fB = jnp.concatenate([fxB, rcb[u.border_block, u.border_slot]])
        Pinv, Wt, Bc = fac["Pinv"], fac["Wt"], fac["Bc"]

        def fwd(prev, inp):  # forward: L y = f
            Pk, Bk, fk = inp
            yk = fk.at[:bw].add(-prev)
            zk = Pk @ yk
            return Bk.T @ zk, zk

        _, zb = lax.scan(fwd, jnp.zeros(bw, f.dtype), (Pinv, Bc, f))
        yB = fB - jnp.einsum("kpt,kp->t", Wt, zb)
        xB = fac["SBinv"] @ yB

        def bwd(xn, inp):  # backward: L^T x = D^{-1} y
            Pk, Bk, Wk, zk = inp
            xk = zk - Pk @ (Bk @ xn + Wk @ xB)
            return xk[:bw], xk

        _, xb = lax.scan(bwd, jnp.zeros(bw, f.dtype), (Pinv, Bc, Wt, zb), reverse=True)
        dxb, dxB = jnp.einsum("kij,kj->ki", fac["Q"], xb[:, :bw])[:, :b], xB[:nB]
        dy_keep, dy_border = xb[:, bw:], xB[nB:]
        dyb = (
            jnp.zeros((K, S.rsize + 1), f.dtype)
            .at[jnp.arange(K)[:, None], u.keep_slot]
            .set(dy_keep)[:, :-1]
        )
        dy = _rows_from_blocks(S, dyb)
        dy = dy.at[u.border_rows].set(dy_border)
        Jdx = _rows_from_blocks(S, J.x_matvec(dxb, dxB))
        dy = jnp.where(ineq, e * (Jdx - rc + d * rs / w), dy)
        ds = jnp.where(ineq, (rs - d * dy) / w, 0.0)
        return dxb, dxB, ds, dy


class DenseLDLKKTSolver(_UnreducedLDL):
    """Unreduced LDL^T of a dense KKT system with exact inertia: the block
    solver's pivot (module docstring) taken over the whole problem, one
    block, every row of ``J`` kept.

    ``W = H + diag(sigma)`` is factored in an orthogonal basis of ``J``'s
    rows (``J^T = Q [R1; 0]``); nothing is condensed, so neither a tiny
    ``delta_c`` nor large Jacobian entries meet ``W`` in one matrix.
    Needs ``m <= N`` (no more rows than variables and slacks).  Cost per
    factorisation ``O((N + m)^3)``; `prepare` does the rotation once for
    all the ``delta_w`` the inertia correction tries."""

    refinement_steps: int = eqx.field(default=2, static=True)
    #: an eigenvalue within this times the block's largest entry counts as zero
    zero_tol: float = eqx.field(default=1e-13, static=True)

    @part("kkt_factor")
    def prepare(self, H, J, sigma, delta_c):
        m, N = J.shape
        if m > N:
            raise ValueError(
                f"DenseLDLKKTSolver needs at most as many constraint rows as variables "
                f"and slacks, got {m} rows and {N} columns; use DenseKKTSolver"
            )
        dt = J.dtype
        dc = jnp.asarray(delta_c, dt)
        W0 = _dense_w(H, jnp.asarray(sigma, dt), 0.0)
        if m == 0:  # no rows: the pivot is W itself
            Q, R1, Ny, ok = jnp.eye(N, dtype=dt), jnp.zeros((0, 0), dt), None, jnp.asarray(True)
        else:
            Q, Rh = jnp.linalg.qr(J.T, mode="complete")
            R1 = Rh[:m]
            Ny, ok = _stacked_inverse(R1, dc)
        return dict(W0=W0, J=J, dc=dc, Q=Q, R1=R1, Ny=Ny, M0=Q.T @ W0 @ Q, ok=ok)

    @part("kkt_factor")
    def factor_prepared(self, prep, delta_w):
        m, N = prep["J"].shape
        dt = prep["J"].dtype
        dw = jnp.asarray(delta_w, dt)
        M = prep["M0"] + dw * jnp.eye(N, dtype=dt)
        if m == 0:
            Pinv, neg, zero = _sym_inverse(M, self.zero_tol)
        else:
            Pinv, neg, zero = _pivot_inverse(M, prep["R1"], prep["Ny"], prep["dc"], self.zero_tol)
        known = prep["ok"]
        ok = known & (neg == 0) & (zero == 0)
        fac = dict(
            Pinv=jnp.where(jnp.isfinite(Pinv), Pinv, 0.0),
            Q=prep["Q"],
            W=prep["W0"] + dw * jnp.eye(N, dtype=dt),
            J=prep["J"],
            dc=prep["dc"],
            inertia=jnp.where(known, jnp.stack([N - neg - zero, m + neg, zero]), -1),
        )
        return fac, ok

    @part("kkt_solve")
    def solve(self, fac, r_x, r_c):
        Q, Pinv = fac["Q"], fac["Pinv"]
        N = Q.shape[0]

        def inner(e_x, e_c):
            u = Pinv @ jnp.concatenate([Q.T @ e_x, e_c])
            return Q @ u[:N], u[N:]

        return _refined(inner, self.refinement_steps, fac["W"], fac["J"], fac["dc"], r_x, r_c)
