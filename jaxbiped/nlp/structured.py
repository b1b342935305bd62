"""Structured (block-tridiagonal plus border) derivatives and KKT solver.

Drop-in replacements for `DenseDerivatives` and
`DenseKKTSolver` whose cost grows linearly with
the number of blocks (collocation knots)::

    from jaxbiped.nlp import minimize, SolverOptions
    from jaxbiped.nlp.structured import (block_structure, stacked_var_block,
        StructuredDerivatives, StructuredKKTSolver)

    var_block = stacked_var_block((N + 1, 5), (N + 1, 5), (N, 4))  # knot of each x_j
    S = block_structure(fun, eq, ineq, x0, var_block, args)       # numpy, once
    opts = SolverOptions(derivatives=StructuredDerivatives(S),
                         kkt_solver=StructuredKKTSolver())
    res = minimize(fun, x0, eq=eq, ineq=ineq, args=args, options=opts)

Reuse the same ``BlockStructure`` object across solves: it is hashed by
identity, so a new one recompiles the solver.  ``hvp_batch`` / ``jvp_batch``
(seeds pushed k at a time instead of all vmapped) trade compile time for run
time: the gait solver pushes its Hessian seeds one at a time and its
Jacobian seeds in two batches (``gait.optimize.solver_options``).
``block_structure(..., hessian="from_jacobian")`` is a cheaper setup with
more Hessian colours (39 instead of 14 on the gait problem at N = 60).

How the solver's problem maps onto the structure
------------------------------------------------
The interior-point loop works on ``z = (x, s)`` with one slack per
inequality and ``c(z) = [eq(x); ineq(x) - s]`` (each row scaled by a
positive factor).  So ``J = [J_x, D]`` where ``D`` has one nonzero per
inequality row (the slack column, ``-scale``) and the slack part of the
Lagrangian Hessian is zero.  `StructuredJacobian` stores ``J_x`` in
row blocks (``Ja`` on the row's own variable block ``k``, ``Jb`` on block
``k + 1``, ``JB`` on the border variables) and ``D`` as a vector ``d (m,)``
(zero on equality rows).  `StructuredHessian` stores the diagonal
blocks, the super-diagonal blocks and the border columns of ``H_xx``.

Derivatives: the Jacobian by colored forward-mode seeds (one batched JVP
per colour plus one for the slack column), the Hessian by colored
forward-over-reverse Hessian-vector products; colours come from greedy
colourings of the patterns (`_structured_pattern`: distance-2 for the
Jacobian, star for the symmetric Hessian, whose entries are then read from
one product or its mirror), so their number does not grow with the number
of blocks.

KKT solve: the slacks are eliminated analytically, the inequality rows and
equality rows are then condensed (``delta_c > 0``) into the x-space matrix
``C = H + diag(sigma_x) + delta_w I + J_x^T E J_x`` with
``E_i = 1/delta_c`` (equality rows) and ``E_i = w_i / (delta_c w_i + d_i^2)``,
``w_i = sigma_s,i + delta_w`` (inequality rows).  By the congruence argument
of `linalg` (block elimination of the ``-delta_c I`` block, then of
the diagonal slack block ``w + d^2/delta_c``), ``K`` has inertia ``(n, m, 0)``
iff every ``w_i + d_i^2/delta_c > 0`` and ``C`` is positive definite.  ``C``
is block-tridiagonal with a border, and a block Cholesky factorisation
(``lax.scan`` along the chain, or odd-even cyclic reduction with
``elimination="cyclic"``, then a dense Cholesky of the border's Schur
complement) succeeds iff ``C`` is positive definite, so the inertia flag is
exact, as in the dense solver.  ``solve`` applies iterative refinement on the
unreduced system, or (``krylov_steps > 0``, the gait solver's default) GMRES
on it, preconditioned by a factor built with a larger ``delta_c``.  Cost per
factorisation ``O(K (b^3 + r b^2 + b^2 n_B +
b n_B^2) + n_B^3)``.
"""

from __future__ import annotations

import numbers

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.scipy.linalg import solve_triangular

from ._scope import part
from ._structured_pattern import (
    BlockStructure,
    SparsityPattern,
    block_structure,
    detect_sparsity,
    greedy_column_coloring,
    greedy_star_coloring,
    stacked_var_block,
    symmetric_recovery,
)
from .linalg import AbstractDerivatives, AbstractKKTSolver, gmres

__all__ = [
    "BlockStructure",
    "SparsityPattern",
    "detect_sparsity",
    "block_structure",
    "stacked_var_block",
    "greedy_column_coloring",
    "greedy_star_coloring",
    "symmetric_recovery",
    "StructuredDerivatives",
    "StructuredKKTSolver",
    "StructuredJacobian",
    "StructuredHessian",
]


# --------------------------------------------------------------------------
# Static index tables (numpy), cached per structure.
# --------------------------------------------------------------------------
_TABLES = {}


def _tables(S: BlockStructure):
    key = id(S)
    hit = _TABLES.get(key)
    if hit is not None and hit[0] is S:
        return hit[1]
    n, m, b = S.n, S.m, S.bsize
    vi, ri, bi = S.var_idx, S.row_idx, S.border_idx
    vi_next = np.concatenate([vi[1:], np.full((1, b), n, np.int64)])
    jp = np.zeros((m + 1, n + 1), bool)
    jp[:m, :n] = S.jac_pattern
    ncj = S.n_jac_colors
    nch = S.n_hess_colors
    jcol = np.concatenate([S.jac_color, [-1]])
    # each Hessian entry's place in the compressed products (padded: row and
    # column n are outside the pattern)
    hrec = np.full((n + 1, n + 1), nch * n, np.int64)
    hrec[:n, :n] = symmetric_recovery(S.hess_pattern, S.hess_color)

    def jgather(rows, cols):
        # rows (..), cols (..) broadcastable; flat index into out (ncj * m + 1)
        rows, cols = np.broadcast_arrays(rows, cols)
        valid = jp[rows, cols] & (jcol[cols] >= 0)
        return np.where(valid, jcol[cols] * m + rows, ncj * m)

    def hgather(rows, cols):
        return hrec[rows, cols]

    t = {}
    t["Ja"] = jgather(ri[:, :, None], vi[:, None, :])
    t["Jb"] = jgather(ri[:, :, None], vi_next[:, None, :])
    t["JB"] = jgather(ri[:, :, None], bi[None, None, :])
    t["Hd"] = hgather(vi[:, :, None], vi[:, None, :])
    t["Ho1"] = hgather(vi[:, :, None], vi_next[:, None, :])  # H[i in k, j in k+1]
    t["Ho2"] = hgather(vi_next[:, None, :], vi[:, :, None])  # H[j in k+1, i in k]
    t["HB1"] = hgather(vi[:, :, None], bi[None, None, :])
    t["HB2"] = hgather(bi[None, None, :], vi[:, :, None])
    t["HBB"] = hgather(bi[:, None], bi[None, :])
    # Seeds in x-space.
    t["jseed"] = (np.arange(ncj)[:, None] == S.jac_color[None, :]).astype(np.float64)
    t["hseed"] = (np.arange(nch)[:, None] == S.hess_color[None, :]).astype(np.float64)
    t["var_pad"] = vi >= n
    t["row_ineq"] = np.concatenate([np.zeros(S.m_eq, bool), np.ones(S.m_in, bool)])
    _TABLES[key] = (S, t)
    return t


# --------------------------------------------------------------------------
# Conversions x-space / rows <-> blocks.
# --------------------------------------------------------------------------
def _x_to_blocks(S, v):
    ve = jnp.concatenate([v, jnp.zeros(1, v.dtype)])
    return ve[S.var_idx], v[S.border_idx]


def _x_from_blocks(S, vb, vB):
    out = jnp.zeros(S.n, vb.dtype).at[S.var_idx.ravel()].set(vb.ravel(), mode="drop")
    return out.at[S.border_idx].set(vB)


def _rows_to_blocks(S, w):
    we = jnp.concatenate([w, jnp.zeros(1, w.dtype)])
    return we[S.row_idx]


def _rows_from_blocks(S, wb):
    return jnp.zeros(S.m, wb.dtype).at[S.row_idx.ravel()].set(wb.ravel(), mode="drop")


def _shift_down(X):
    """out[k] = X[k - 1], out[0] = 0."""
    return jnp.concatenate([jnp.zeros_like(X[:1]), X[:-1]], axis=0)


def _shift_up(X):
    """out[k] = X[k + 1], out[K - 1] = 0."""
    return jnp.concatenate([X[1:], jnp.zeros_like(X[:1])], axis=0)


# --------------------------------------------------------------------------
# Structured matrices (pytrees; the structure is static aux data).
# --------------------------------------------------------------------------
@jax.tree_util.register_pytree_node_class
class StructuredJacobian:
    """``J = [J_x, D]`` of ``c(z)``, ``z = (x, s)``: ``Ja, Jb (K, R, b)``,
    ``JB (K, R, n_B)`` (row block ``k`` on variable blocks ``k``, ``k + 1``
    and the border) and ``d (m,)`` (slack column entry of each row, zero for
    equality rows).  ``v * J`` with ``v`` of shape ``(m,)`` or ``(m, 1)``
    scales the rows."""

    def __init__(self, Ja, Jb, JB, d, structure):
        self.Ja, self.Jb, self.JB, self.d = Ja, Jb, JB, d
        self.structure = structure

    def tree_flatten(self):
        return (self.Ja, self.Jb, self.JB, self.d), self.structure

    @classmethod
    def tree_unflatten(cls, aux, leaves):
        return cls(*leaves, aux)

    def scale_rows(self, v):
        v = jnp.reshape(v, (-1,))
        vb = _rows_to_blocks(self.structure, v)[..., None]
        return StructuredJacobian(
            self.Ja * vb, self.Jb * vb, self.JB * vb, self.d * v, self.structure
        )

    def __rmul__(self, other):
        other = jnp.asarray(other)
        if other.ndim == 0:
            return StructuredJacobian(
                self.Ja * other, self.Jb * other, self.JB * other, self.d * other, self.structure
            )
        if other.shape not in ((self.structure.m,), (self.structure.m, 1)):
            raise ValueError(f"cannot scale a StructuredJacobian by shape {other.shape}")
        return self.scale_rows(other)

    __mul__ = __rmul__

    def x_matvec(self, vb, vB):
        """``J_x v`` in row blocks ``(K, R)`` from blocked ``v``."""
        return (
            jnp.einsum("krb,kb->kr", self.Ja, vb)
            + jnp.einsum("krb,kb->kr", self.Jb, _shift_up(vb))
            + jnp.einsum("krl,l->kr", self.JB, vB)
        )

    def x_rmatvec(self, wb):
        """``J_x^T w`` in variable blocks from row blocks ``wb (K, R)``."""
        xb = jnp.einsum("krb,kr->kb", self.Ja, wb) + _shift_down(
            jnp.einsum("krb,kr->kb", self.Jb, wb)
        )
        xB = jnp.einsum("krl,kr->l", self.JB, wb)
        return xb, xB

    def todense(self):
        """Dense ``(m, n + m_in)`` matrix (for tests)."""
        return jax.jit(lambda J: J._todense())(self)

    def _todense(self):
        S = self.structure
        n, m, me = S.n, S.m, S.m_eq
        out = jnp.zeros((m + 1, n + 1), self.Ja.dtype)
        ri = S.row_idx[:, :, None]
        vi = S.var_idx[:, None, :]
        vn = np.concatenate([S.var_idx[1:], np.full((1, S.bsize), n)])[:, None, :]
        out = out.at[np.broadcast_to(ri, self.Ja.shape), np.broadcast_to(vi, self.Ja.shape)].add(
            self.Ja
        )
        out = out.at[np.broadcast_to(ri, self.Jb.shape), np.broadcast_to(vn, self.Jb.shape)].add(
            self.Jb
        )
        bi = np.broadcast_to(S.border_idx[None, None, :], self.JB.shape)
        out = out.at[np.broadcast_to(ri, self.JB.shape), bi].add(self.JB)
        Jx = out[:m, :n]
        Js = (
            jnp.zeros((m, S.m_in), Jx.dtype)
            .at[me + np.arange(S.m_in), np.arange(S.m_in)]
            .set(self.d[me:])
        )
        return jnp.concatenate([Jx, Js], axis=1)


@jax.tree_util.register_pytree_node_class
class StructuredHessian:
    """x-part of the Lagrangian Hessian (slack part is zero): ``Hd (K, b, b)``
    diagonal blocks, ``Ho (K, b, b)`` with ``Ho[k] = H[block k, block k+1]``,
    ``HB (K, b, n_B)`` border columns, ``HBB (n_B, n_B)``."""

    def __init__(self, Hd, Ho, HB, HBB, structure):
        self.Hd, self.Ho, self.HB, self.HBB = Hd, Ho, HB, HBB
        self.structure = structure

    def tree_flatten(self):
        return (self.Hd, self.Ho, self.HB, self.HBB), self.structure

    @classmethod
    def tree_unflatten(cls, aux, leaves):
        return cls(*leaves, aux)

    def matvec(self, vb, vB):
        yb = (
            jnp.einsum("kij,kj->ki", self.Hd, vb)
            + jnp.einsum("kij,kj->ki", self.Ho, _shift_up(vb))
            + _shift_down(jnp.einsum("kij,ki->kj", self.Ho, vb))
            + jnp.einsum("kil,l->ki", self.HB, vB)
        )
        yB = jnp.einsum("kil,ki->l", self.HB, vb) + self.HBB @ vB
        return yb, yB

    def todense(self):
        """Dense ``(n + m_in, n + m_in)`` matrix (for tests)."""
        return jax.jit(lambda H: H._todense())(self)

    def _todense(self):
        S = self.structure
        n = S.n
        N = n + S.m_in

        def col(e):
            return _x_from_blocks(S, *self.matvec(*_x_to_blocks(S, e)))

        Hx = jax.vmap(col, out_axes=1)(jnp.eye(n, dtype=self.Hd.dtype))
        return jnp.zeros((N, N), Hx.dtype).at[:n, :n].set(Hx)


# --------------------------------------------------------------------------
# Derivative evaluator.
# --------------------------------------------------------------------------
def _hess_vec(H, v):
    """H @ v for v over (x, s) (the slack block of H is zero)."""
    S = H.structure
    vb, vB = _x_to_blocks(S, v[: S.n])
    yb, yB = H.matvec(vb, vB)
    return jnp.concatenate([_x_from_blocks(S, yb, yB), jnp.zeros(S.m_in, v.dtype)])


def _jac_vec(J, v):
    """J @ v for v over (x, s)."""
    S = J.structure
    vb, vB = _x_to_blocks(S, v[: S.n])
    out = _rows_from_blocks(S, J.x_matvec(vb, vB))
    vs = jnp.concatenate([jnp.zeros(S.m_eq, v.dtype), v[S.n :]])
    return out + J.d * vs


def _jac_t_vec(J, w):
    """J^T @ w over (x, s)."""
    S = J.structure
    xb, xB = J.x_rmatvec(_rows_to_blocks(S, w))
    return jnp.concatenate([_x_from_blocks(S, xb, xB), (J.d * w)[S.m_eq :]])


class StructuredDerivatives(AbstractDerivatives):
    """Colored-AD derivative evaluator for a `BlockStructure`.

    ``jacobian(c, z)`` costs one batched JVP of ``c`` with
    ``S.n_jac_colors + 1`` tangents, ``hessian(lag, z)`` one batched
    forward-over-reverse HVP with ``S.n_hess_colors`` tangents.
    ``z`` is ``(x, s)`` with ``x`` of size ``S.n`` and ``S.m_in`` slacks.

    ``jvp_batch`` / ``hvp_batch``: how the seeds are pushed through: ``None``
    (default) vmaps all of them at once; an integer ``k`` uses
    ``lax.map(..., batch_size=k)`` (``k`` at a time, sequentially; the last
    batch padded with zero seeds).  Some models batch badly under ``vmap``;
    a loop avoids that, at the price of compiling it.
    """

    structure: BlockStructure = eqx.field(static=True)
    jvp_batch: int | None = eqx.field(default=None, static=True)
    hvp_batch: int | None = eqx.field(default=None, static=True)

    @staticmethod
    def _push(f, seeds, batch):
        if batch is None:
            return jax.vmap(f)(seeds)
        # zero seeds pad the last batch: lax.map would otherwise compile a
        # second copy of f for the remainder
        k, b = seeds.shape[0], int(batch)
        pad = -k % b
        if pad:
            seeds = jnp.concatenate([seeds, jnp.zeros((pad,) + seeds.shape[1:], seeds.dtype)])
        return jax.tree_util.tree_map(lambda a: a[:k], lax.map(f, seeds, batch_size=b))

    def _check(self, z):
        S = self.structure
        if z.shape != (S.n + S.m_in,):
            raise ValueError(
                f"StructuredDerivatives built for n={S.n}, m_in={S.m_in}, got z of shape {z.shape}"
            )

    @part("gradient")
    def gradient(self, f, x):
        return jax.grad(f)(x)

    @part("gradient")
    def value_and_gradient(self, f, x):
        return jax.value_and_grad(f)(x)

    @part("jacobian")
    def value_and_jacobian(self, c, z):
        S = self.structure
        self._check(z)
        t = _tables(S)
        n, mi = S.n, S.m_in
        seeds = np.zeros((S.n_jac_colors + 1, n + mi))
        seeds[:-1, :n] = t["jseed"]
        seeds[-1, n:] = 1.0
        seeds = jnp.asarray(seeds, z.dtype)
        # every pushforward computes c(z) too: keep one (no extra copy of c)
        vals, out = self._push(
            lambda v: jax.jvp(c, (z,), (v,)), seeds, self.jvp_batch
        )  # (nc + 1, m) each
        d = jnp.where(t["row_ineq"], out[-1], 0.0)
        flat = jnp.concatenate([out[:-1].ravel(), jnp.zeros(1, out.dtype)])
        return vals[0], StructuredJacobian(flat[t["Ja"]], flat[t["Jb"]], flat[t["JB"]], d, S)

    @part("hessian")
    def hessian(self, lag, z):
        S = self.structure
        self._check(z)
        t = _tables(S)
        n, mi = S.n, S.m_in
        seeds = np.zeros((S.n_hess_colors, n + mi))
        seeds[:, :n] = t["hseed"]
        seeds = jnp.asarray(seeds, z.dtype)
        g = jax.grad(lag)
        if S.n_hess_colors:
            out = self._push(lambda v: jax.jvp(g, (z,), (v,))[1], seeds, self.hvp_batch)[:, :n]
        else:  # linear Lagrangian
            out = jnp.zeros((0, n), z.dtype)
        flat = jnp.concatenate([out.ravel(), jnp.zeros(1, out.dtype)])
        Hd = flat[t["Hd"]]
        Hd = 0.5 * (Hd + jnp.swapaxes(Hd, 1, 2))
        Ho = 0.5 * (flat[t["Ho1"]] + flat[t["Ho2"]])
        HB = 0.5 * (flat[t["HB1"]] + flat[t["HB2"]])
        HBB = flat[t["HBB"]]
        HBB = 0.5 * (HBB + HBB.T)
        return StructuredHessian(Hd, Ho, HB, HBB, S)

    def hess_vec(self, H, v):
        return _hess_vec(H, v)

    def jac_vec(self, J, v):
        return _jac_vec(J, v)

    def jac_t_vec(self, J, w):
        return _jac_t_vec(J, w)

    def jac_row_max_abs(self, J):
        S = J.structure
        rb = jnp.maximum(
            jnp.max(jnp.abs(J.Ja), axis=2, initial=0.0), jnp.max(jnp.abs(J.Jb), axis=2, initial=0.0)
        )
        rb = jnp.maximum(rb, jnp.max(jnp.abs(J.JB), axis=2, initial=0.0))
        return jnp.maximum(_rows_from_blocks(S, rb), jnp.abs(J.d))


# --------------------------------------------------------------------------
# KKT solver.
# --------------------------------------------------------------------------
def _tri(L, B, trans=False):
    return solve_triangular(L, B, lower=True, trans="T" if trans else "N")


# --------------------------------------------------------------------------
# Block Cholesky of the condensed matrix: chain blocks, then the border.
#
# Both eliminations factor P C P^T = L L^T for a block permutation P that
# keeps the border last; they return a dict of factor pieces and the
# success flag (every pivot block positive definite, i.e. C is).
# --------------------------------------------------------------------------
def _border_factor(SB):
    if SB.shape[0] == 0:
        return SB, jnp.asarray(True)
    LBB = jnp.linalg.cholesky(SB)
    return LBB, jnp.all(jnp.isfinite(LBB))


def _sequential_factor(Cd, Co, CkB, CBB):
    """Blocks 0, 1, ..., K-1 in order: a K-step scan."""
    b, nB = Cd.shape[1], CBB.shape[0]
    dt = Cd.dtype

    def step(carry, inp):
        Lsub, LBp = carry
        Ck, CkBk, Cnext = inp
        L = jnp.linalg.cholesky(Ck - Lsub @ Lsub.T)
        LB = _tri(L, (CkBk.T - LBp @ Lsub.T).T).T  # (nB, b)
        Lsub_next = _tri(L, Cnext).T  # C[k+1, k] L_k^{-T}
        return (Lsub_next, LB), (L, Lsub, LB)

    init = (jnp.zeros((b, b), dt), jnp.zeros((nB, b), dt))
    _, (L, Lsub, LB) = lax.scan(step, init, (Cd, CkB, Co))
    LBB, okB = _border_factor(CBB - jnp.einsum("klb,kjb->lj", LB, LB))
    return dict(L=L, Lsub=Lsub, LB=LB, LBB=LBB), jnp.all(jnp.isfinite(L)) & okB


def _cyclic_factor(Cd, Co, CkB, CBB):
    """Odd-even reduction: eliminate the odd blocks of the chain (each
    coupled only to its two even neighbours, so all at once), which leaves
    a block-tridiagonal chain of the even blocks; repeat down to one block.
    The chain is padded to a power of two with decoupled identity blocks.

    Level pieces, for the eliminated block ``i = 2j + 1`` with Cholesky
    factor ``L_i``: ``Linv = L_i^-1``, ``X = Linv C[i-1, i]^T``,
    ``Y = Linv C[i, i+1]``, ``Z = Linv C[i, border]`` (one triangular solve
    for all four); the kept chain then has ``D[2j] -= X^T X + (Y^T Y)[j-1]``,
    ``C'[2j, 2j+2] = -X^T Y`` and the border ``-= X^T Z``, ``(Y^T Z)[j-1]``,
    ``Z^T Z``.  The solves then need products only: on the CPU each
    distinct triangular solve costs XLA about 0.2 s of compilation, and a
    batch of small ones one LAPACK call per block."""
    K, b = Cd.shape[0], Cd.shape[1]
    nB = CBB.shape[0]
    dt = Cd.dtype
    Kp = 1 << max(K - 1, 0).bit_length()
    pad = Kp - K
    eye = jnp.eye(b, dtype=dt)
    D = jnp.concatenate([Cd, jnp.broadcast_to(eye, (pad, b, b))])
    E = jnp.concatenate([Co, jnp.zeros((pad,) + Co.shape[1:], dt)])  # E[k] = C[k, k+1]
    B = jnp.concatenate([CkB, jnp.zeros((pad,) + CkB.shape[1:], dt)])
    SB = CBB
    levels, ok = [], jnp.asarray(True)
    while D.shape[0] > 1:
        L = jnp.linalg.cholesky(D[1::2])
        k = L.shape[0]
        R = _tri(
            L,
            jnp.concatenate(
                [jnp.broadcast_to(eye, (k, b, b)), jnp.swapaxes(E[0::2], 1, 2), E[1::2], B[1::2]],
                axis=2,
            ),
        )
        Linv, X, Y, Z = R[..., :b], R[..., b : 2 * b], R[..., 2 * b : 3 * b], R[..., 3 * b :]
        D = (
            D[0::2]
            - jnp.einsum("kij,kil->kjl", X, X)
            - _shift_down(jnp.einsum("kij,kil->kjl", Y, Y))
        )
        E = -jnp.einsum("kij,kil->kjl", X, Y)
        B = (
            B[0::2]
            - jnp.einsum("kij,kil->kjl", X, Z)
            - _shift_down(jnp.einsum("kij,kil->kjl", Y, Z))
        )
        SB = SB - jnp.einsum("kij,kil->jl", Z, Z)
        ok = ok & jnp.all(jnp.isfinite(L))
        levels.append(dict(Linv=Linv, X=X, Y=Y, Z=Z))
    L0 = jnp.linalg.cholesky(D[0])
    R0 = _tri(L0, jnp.concatenate([eye, B[0]], axis=1))
    L0inv, Z0 = R0[:, :b], R0[:, b:]
    ok = ok & jnp.all(jnp.isfinite(L0))
    LBB, okB = _border_factor(SB - Z0.T @ Z0)
    LBBinv = _tri(LBB, jnp.eye(nB, dtype=dt)) if nB else LBB
    return dict(levels=levels, L0inv=L0inv, Z0=Z0, LBBinv=LBBinv), ok & okB


def condensed_blocks(Cd, Co, CkB, CBB, Ja, Jb, JB, eb):
    """``C + J^T E J`` in blocks: the diagonal blocks ``Cd (K, b, b)``, the
    super-diagonal ones ``Co`` (``C[k, k+1]``), the border columns ``CkB (K,
    b, n_B)`` and the border block ``CBB``, each plus its part of ``J^T E
    J`` for row blocks ``Ja``, ``Jb`` (on blocks ``k``, ``k + 1``), ``JB``
    (on the border) and row weights ``eb (K, R, 1)``."""
    JaE, JbE = Ja * eb, Jb * eb
    Cd = Cd + jnp.einsum("kri,krj->kij", JaE, Ja) + _shift_down(jnp.einsum("kri,krj->kij", JbE, Jb))
    Co = Co + jnp.einsum("kri,krj->kij", JaE, Jb)
    CkB = (
        CkB + jnp.einsum("kri,krl->kil", JaE, JB) + _shift_down(jnp.einsum("kri,krl->kil", JbE, JB))
    )
    CBB = CBB + jnp.einsum("krl,krj->lj", JB * eb, JB)
    return Cd, Co, CkB, CBB


def _finite_factor(chain, ok):
    """Replace a failed factor by identity pivots and zero couplings."""

    def fix(path, a):
        name = path[-1].key
        if name in ("L", "LBB", "Linv", "L0inv", "LBBinv"):
            return jnp.where(ok, a, jnp.broadcast_to(jnp.eye(a.shape[-1], dtype=a.dtype), a.shape))
        return jnp.where(ok, a, 0.0)

    return jax.tree_util.tree_map_with_path(fix, chain)


def _sequential_solve(chain, rb, rB):
    """Solve C x = r with the factor: ``rb (K, b)`` on the chain blocks,
    ``rB (nB,)`` on the border; returns ``(xb, xB)``."""
    L, Lsub, LB, LBB = chain["L"], chain["Lsub"], chain["LB"], chain["LBB"]

    def fwd(yp, inp):
        Lk, Ls, r = inp
        y = _tri(Lk, r - Ls @ yp)
        return y, y

    _, y = lax.scan(fwd, jnp.zeros(rb.shape[1], rb.dtype), (L, Lsub, rb))
    yB = _tri(LBB, rB - jnp.einsum("klb,kb->l", LB, y))
    xB = _tri(LBB, yB, trans=True)
    tt = y - jnp.einsum("klb,l->kb", LB, xB)

    def bwd(xn, inp):
        Lk, Lsn, tk = inp
        x = _tri(Lk, tk - Lsn.T @ xn, trans=True)
        return x, x

    _, x = lax.scan(bwd, jnp.zeros(rb.shape[1], rb.dtype), (L, _shift_up(Lsub), tt), reverse=True)
    return x, xB


def _mv(A, v):
    """``A (k, i, j) @ v (k, j)`` per block, as a multiply and a sum: XLA
    fuses these with their neighbours, where a dot is a kernel of its own
    (the sizes are tiny, so kernels, not flops, are the cost)."""
    return jnp.sum(A * v[:, None, :], axis=2)


def _mtv(A, v):
    """``A (k, i, j)^T @ v (k, i)`` per block."""
    return jnp.sum(A * v[:, :, None], axis=1)


def _cyclic_solve(chain, rb, rB):
    """As `_sequential_solve`, with `_cyclic_factor`'s factor."""
    K, b = rb.shape
    levels, L0inv, Z0, LBBinv = chain["levels"], chain["L0inv"], chain["Z0"], chain["LBBinv"]
    Kp = 2 * levels[0]["Linv"].shape[0] if levels else 1
    r = jnp.concatenate([rb, jnp.zeros((Kp - K, b), rb.dtype)])
    ys = []
    for lv in levels:  # forward: L y = r, level by level
        y = _mv(lv["Linv"], r[1::2])
        r = r[0::2] - _mtv(lv["X"], y) - _shift_down(_mtv(lv["Y"], y))
        rB = rB - jnp.sum(_mtv(lv["Z"], y), axis=0)
        ys.append(y)
    y0 = L0inv @ r[0]
    xB = LBBinv.T @ (LBBinv @ (rB - Z0.T @ y0))
    x = (L0inv.T @ (y0 - Z0 @ xB))[None]
    for lv, y in zip(reversed(levels), reversed(ys), strict=False):  # backward: L^T x = y
        t = y - _mv(lv["X"], x) - _mv(lv["Y"], _shift_up(x)) - jnp.sum(lv["Z"] * xB, axis=2)
        xo = _mtv(lv["Linv"], t)
        x = jnp.stack([x, xo], axis=1).reshape(-1, b)
    return x[:K], xB


#: chain elimination name -> (factor, solve)
_ELIMINATIONS = {
    "sequential": (_sequential_factor, _sequential_solve),
    "cyclic": (_cyclic_factor, _cyclic_solve),
}


class StructuredKKTSolver(AbstractKKTSolver):
    """Block-tridiagonal-plus-border Cholesky of the condensed KKT matrix
    (exact inertia test) with iterative refinement, or GMRES preconditioned
    by the factor (`krylov_steps`), on the unreduced system.
    Consumes `StructuredJacobian` / `StructuredHessian`."""

    refinement_steps: int = eqx.field(default=3, static=True)
    #: refinement stops early once the unreduced residual's largest entry is
    #: at most this times the right-hand side's (after at least one step,
    #: like IPOPT's min_refinement_steps = 1); 0 always takes every step
    refinement_tol: float = eqx.field(default=1e-12, static=True)
    #: 0: iterative refinement on the system as given (the class default;
    #: its inertia test is exact). k > 0: the condensed factor is built with
    #: delta_c raised to at least `precond_delta_c` and preconditions GMRES
    #: (two restarts of at most k steps) on the system with the delta_c asked
    #: for; a tiny delta_c then no longer swamps H in the condensed matrix
    #: (docs/solver.md, "Near-feasible stalls and the GMRES solve"). A factor that succeeds with
    #: the raised delta_c still certifies the inertia asked for. The gait
    #: solver's default (`gait.solver_options`) is k = 20, krylov_tol = 1e-12.
    krylov_steps: int = eqx.field(default=0, static=True)
    precond_delta_c: float = eqx.field(default=1e-8, static=True)
    #: GMRES stops once ||residual||_2 <= krylov_tol ||rhs||_2 (0: every step)
    krylov_tol: float = eqx.field(default=0.0, static=True)
    #: order of the block elimination along the chain: "sequential" (one
    #: block after another, a K-step scan; the default) or "cyclic" (odd-even
    #: reduction: log2(K) levels of batched block operations, for hardware
    #: where a long scan of tiny steps is what costs). Both are a Cholesky
    #: factorisation of a symmetric permutation of the condensed matrix, so
    #: both test its definiteness exactly. The cyclic order compiles longer
    #: (docs/solver.md).
    elimination: str = eqx.field(default="sequential", static=True)

    def __check_init__(self):
        def count(v):
            return isinstance(v, numbers.Integral) and not isinstance(v, bool) and v >= 0

        def real(v, positive):
            return (
                isinstance(v, numbers.Real)
                and not isinstance(v, bool)
                and (v > 0 if positive else v >= 0)
            )

        for name, ok, want in [
            (
                "elimination",
                lambda v: isinstance(v, str) and v in _ELIMINATIONS,
                f"one of {sorted(_ELIMINATIONS)}",
            ),
            ("refinement_steps", count, "a non-negative integer"),
            ("krylov_steps", count, "a non-negative integer"),
            ("refinement_tol", lambda v: real(v, False), ">= 0"),
            ("krylov_tol", lambda v: real(v, False), ">= 0"),
            ("precond_delta_c", lambda v: real(v, True), "> 0"),
        ]:
            if not ok(getattr(self, name)):
                raise ValueError(f"{name} must be {want}, got {getattr(self, name)!r}")

    @part("kkt_factor")
    def factor(self, H, J, sigma, delta_w, delta_c):
        S = J.structure
        n, me, K, b, nB = S.n, S.m_eq, S.nblocks, S.bsize, S.nborder
        t = _tables(S)
        dt = J.Ja.dtype
        dw = jnp.asarray(delta_w, dt)
        dc_true = jnp.asarray(delta_c, dt)
        dc = jnp.maximum(dc_true, self.precond_delta_c) if self.krylov_steps else dc_true
        sigma = jnp.asarray(sigma, dt)
        sx, ss = sigma[:n], sigma[n:]
        ineq = t["row_ineq"]
        d = J.d
        w = jnp.concatenate([jnp.ones(me, dt), ss + dw])  # slack diagonal (1: placeholder)
        den = dc * w + d * d
        p = jnp.where(ineq, den / dc, 1.0)  # slack pivots w + d^2/dc
        slack_ok = jnp.all(jnp.where(ineq, den > 0, True))
        p = jnp.where(p > 0, p, 1.0)
        e = jnp.where(ineq, w / jnp.where(den > 0, den, 1.0), 1.0 / dc)
        eb = _rows_to_blocks(S, e)[..., None]  # (K, R, 1), pads 0
        wx_b, wx_B = _x_to_blocks(S, sx + dw)
        wx_b = jnp.where(t["var_pad"], 1.0, wx_b)

        if H is None:
            Hd = jnp.zeros((K, b, b), dt)
            Ho = jnp.zeros((K, b, b), dt)
            HB = jnp.zeros((K, b, nB), dt)
            HBB = jnp.zeros((nB, nB), dt)
        else:
            Hd, Ho, HB, HBB = H.Hd, H.Ho, H.HB, H.HBB
        Cd, Co, CkB, CBB = condensed_blocks(
            Hd + jax.vmap(jnp.diag)(wx_b), Ho, HB, HBB + jnp.diag(wx_B), J.Ja, J.Jb, J.JB, eb
        )

        chain, ok = _ELIMINATIONS[self.elimination][0](Cd, Co, CkB, CBB)
        ok = ok & slack_ok
        # Keep the pytree finite so a failed factor never poisons selects.
        chain = _finite_factor(chain, ok)
        Hs = StructuredHessian(Hd, Ho, HB, HBB, S)
        fac = dict(
            chain=chain,
            J=J,
            H=Hs,
            wx_b=wx_b,
            wx_B=wx_B,
            w=w,
            p=p,
            dc=dc,
            dc_true=dc_true,
            sig_dw=sigma + dw,
        )
        return fac, ok

    @part("condensed_solve")
    def _reduced_solve(self, fac, S, rxb, rxB, rs, rc):
        """Solve with the condensed factor; vectors: x blocked, slacks (m,)
        (zero on equality rows), rows (m,)."""
        J, dc, p = fac["J"], fac["dc"], fac["p"]
        d = J.d
        g = rc / dc - d / (dc * p) * (rs + d * rc / dc)
        gb, gB = J.x_rmatvec(_rows_to_blocks(S, g))
        dxb, dxB = _ELIMINATIONS[self.elimination][1](fac["chain"], rxb + gb, rxB + gB)
        Jdx = _rows_from_blocks(S, J.x_matvec(dxb, dxB))
        ds = (rs + d * rc / dc - d * Jdx / dc) / p
        ds = jnp.where(_tables(S)["row_ineq"], ds, 0.0)
        dy = (Jdx + d * ds - rc) / dc
        return dxb, dxB, ds, dy

    @part("kkt_solve")
    def solve(self, fac, r_x, r_c):
        if not self.krylov_steps:
            return self._refined_solve(fac, r_x, r_c)
        J, H = fac["J"], fac["H"]
        N = r_x.shape[0]

        def matvec(v):  # the unreduced KKT matrix with the delta_c asked for
            vx, vy = v[:N], v[N:]
            top = _hess_vec(H, vx) + _jac_t_vec(J, vy) + fac["sig_dw"] * vx
            return jnp.concatenate([top, _jac_vec(J, vx) - fac["dc_true"] * vy])

        def precond(v):  # one condensed solve: GMRES does the refining
            a, c = self._refined_solve(fac, v[:N], v[N:], steps=0)
            return jnp.concatenate([a, c])

        sol = gmres(
            matvec, precond, jnp.concatenate([r_x, r_c]), self.krylov_steps, rtol=self.krylov_tol
        )
        return sol[:N], sol[N:]

    def _refined_solve(self, fac, r_x, r_c, steps=None):
        steps = self.refinement_steps if steps is None else steps
        return refined_unreduced_solve(
            fac, r_x, r_c, steps, self.refinement_tol, self._reduced_solve
        )


def refined_unreduced_solve(fac, r_x, r_c, steps, tol, reduced_solve):
    """Iterative refinement on the unreduced system ``(x, s, y)``.

    ``reduced_solve(fac, S, rxb, rxB, rs, rc) -> (dxb, dxB, ds, dy)`` is one
    solve with the factor (x blocked, slacks ``(m,)`` zero on equality rows,
    rows ``(m,)``); ``fac`` holds the system's pieces ``J``, ``H``,
    ``wx_b``, ``wx_B`` (the x diagonal ``sigma_x + delta_w``, blocked),
    ``w`` (the slack diagonal) and ``dc`` (the delta_c of the system solved).
    ``steps`` refinements at most (0: the plain solve); they stop early once
    the residual's largest entry is at most ``tol`` times the right-hand
    side's (after at least one)."""
    J = fac["J"]
    S = J.structure
    n, me = S.n, S.m_eq
    H, dc, w = fac["H"], fac["dc"], fac["w"]
    ineq = _tables(S)["row_ineq"]
    rxb, rxB = _x_to_blocks(S, r_x[:n])
    rs = jnp.concatenate([jnp.zeros(me, r_x.dtype), r_x[n:]])
    wb = jnp.where(_tables(S)["var_pad"], 0.0, fac["wx_b"])

    def residual(sol):
        """Residual of the unreduced system at sol."""
        dxb, dxB, ds, dy = sol
        hb, hB = H.matvec(dxb, dxB)
        jb, jB = J.x_rmatvec(_rows_to_blocks(S, dy))
        ex_b = rxb - (hb + wb * dxb + jb)
        ex_B = rxB - (hB + fac["wx_B"] * dxB + jB)
        es = jnp.where(ineq, rs - (w * ds + J.d * dy), 0.0)
        Jdx = _rows_from_blocks(S, J.x_matvec(dxb, dxB))
        ec = r_c - (Jdx + J.d * ds - dc * dy)
        return ex_b, ex_B, es, ec

    def correct(sol, res):
        c = reduced_solve(fac, S, *res)
        return tuple(a + b for a, b in zip(sol, c, strict=False))

    zero = (jnp.zeros_like(rxb), jnp.zeros_like(rxB), jnp.zeros_like(rs), jnp.zeros_like(r_c))
    rhs = (rxb, rxB, rs, r_c)  # the residual at zero
    if steps == 0:
        sol = correct(zero, rhs)
    else:

        def big(res):
            return jnp.max(jnp.array([jnp.max(jnp.abs(a), initial=0.0) for a in res]))

        scale = tol * big(rhs)

        def more(c):
            _, res, k = c
            # k corrections so far: the plain solve, then refinements
            return (k < steps + 1) & ((k < 2) | (big(res) > scale))

        def body(c):
            # One traced copy of the correction and of the residual: the
            # first pass, from zero, is the plain condensed solve.
            sol, res, k = c
            sol = correct(sol, res)
            return sol, residual(sol), k + 1

        sol, _, _ = lax.while_loop(more, body, (zero, rhs, jnp.asarray(0, jnp.int32)))
    dxb, dxB, ds, dy = sol
    dx = jnp.concatenate([_x_from_blocks(S, dxb, dxB), ds[me:]])
    return dx, dy
