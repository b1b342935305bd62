"""Sparsity detection, block structure and colouring (numpy, outside jit).

Everything here runs once, before the solve, on concrete arrays.  The result
is a `BlockStructure`: an ordering of the variables ``x`` into a chain
of blocks ``0..K-1`` plus a small dense *border*, and of the constraint rows
``[eq; ineq]`` into the same blocks, such that

* every row touches the chain blocks ``k`` and ``k+1`` at most (plus border
  variables), where ``k`` is the block the row is assigned to;
* every Hessian entry couples chain blocks at most one apart (or a border
  variable with anything).

Then ``H``, ``J^T E J`` (any diagonal ``E``) and so the condensed KKT matrix
are block-tridiagonal with a dense border ("arrow") and can be factored in
``O(K (b^3 + b^2 n_B) + n_B^3)``.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np


class SparsityPattern(NamedTuple):
    """Boolean patterns in x-space: ``jac (m_eq + m_in, n)``, ``hess (n, n)``
    (pattern of the Lagrangian Hessian, symmetric, i.e. the union of the
    objective's and all constraint rows' Hessians)."""

    jac: np.ndarray
    hess: np.ndarray
    m_eq: int
    m_in: int


def _ravel_fn(g, args):
    if g is None:
        return None
    return lambda x: jnp.ravel(g(x, *args)).astype(jnp.float64)


def _dense_by_chunks(f, n, chunk, *args):
    """Stack ``f(*args, e_j)`` (``f`` jitted and vmapped over the last
    argument) for all unit vectors, in chunks of ``chunk``."""
    eye = np.eye(n)
    out = []
    for i in range(0, n, chunk):
        E = eye[i : i + chunk]
        pad = chunk - E.shape[0]
        if pad:
            E = np.concatenate([E, np.zeros((pad, n))])
        out.append(np.asarray(f(*args, jnp.asarray(E)))[: chunk - pad])
    return np.concatenate(out, axis=0)  # (n, out_dim)


def detect_sparsity(
    fun, eq, ineq, x0, args=(), *, n_points=3, scale=0.1, seed=0, chunk=256, hessian="detect"
) -> SparsityPattern:
    """Sparsity patterns of the constraint Jacobian and Lagrangian Hessian.

    Evaluates the dense Jacobian of ``[eq; ineq]`` and the dense Hessian of
    ``fun + r . [eq; ineq]`` (random multipliers ``r``) at ``n_points``
    random points ``x0 + scale * (1 + |x0|) * N(0, 1)`` and returns the union
    of the nonzero patterns.  Runs once, outside jit (cost: ``n`` JVPs and
    ``n`` Hessian-vector products per point, in chunks of ``chunk``).

    ``hessian="from_jacobian"`` skips the constraint Hessians: the pattern of
    each row's Hessian is taken as (support of the row) x (support of the
    row), a superset, so only the objective's Hessian is sampled (cheaper
    setup, possibly a few more colours).

    An entry that happens to vanish at all sample points (e.g. behind a
    ``where``/``max`` branch that none of them takes) is missed; pass a
    larger ``scale``/``n_points``, or OR extra entries into the result.
    """
    x0 = np.asarray(x0, dtype=np.float64)
    if x0.ndim != 1:
        raise ValueError("x0 must be 1-D")
    n = x0.size
    e_, i_ = _ravel_fn(eq, args), _ravel_fn(ineq, args)
    me = 0 if e_ is None else int(jax.eval_shape(e_, x0).shape[0])
    mi = 0 if i_ is None else int(jax.eval_shape(i_, x0).shape[0])
    m = me + mi

    def c(x):
        parts = [jnp.zeros(0)]
        if me:
            parts.append(e_(x))
        if mi:
            parts.append(i_(x))
        return jnp.concatenate(parts)

    if hessian not in ("detect", "from_jacobian"):
        raise ValueError("hessian must be 'detect' or 'from_jacobian'")
    with_c = hessian == "detect"

    def lag(z, r):
        f = jnp.asarray(fun(z, *args), jnp.float64).reshape(())
        return f + jnp.dot(r, c(z)) if with_c else f

    chunk = max(1, min(chunk, n))
    jvp_c = jax.jit(jax.vmap(lambda x, t: jax.jvp(c, (x,), (t,))[1], in_axes=(None, 0)))
    hvp = jax.jit(
        jax.vmap(
            lambda x, r, t: jax.jvp(lambda z: jax.grad(lag)(z, r), (x,), (t,))[1],
            in_axes=(None, None, 0),
        )
    )
    rng = np.random.default_rng(seed)
    jp = np.zeros((m, n), bool)
    hp = np.zeros((n, n), bool)
    for _ in range(n_points):
        x = jnp.asarray(x0 + scale * (1.0 + np.abs(x0)) * rng.standard_normal(n))
        r = jnp.asarray(rng.standard_normal(m))
        if m:
            jp |= _dense_by_chunks(jvp_c, n, chunk, x).T != 0
        hp |= _dense_by_chunks(hvp, n, chunk, x, r) != 0
    if not with_c and m:
        jf = jp.astype(np.float64)
        hp |= (jf.T @ jf) > 0
    hp = hp | hp.T
    return SparsityPattern(jac=jp, hess=hp, m_eq=me, m_in=mi)


def stacked_var_block(*layout):
    """``var_block`` for a decision vector made of stacked per-knot arrays.

    ``layout`` is a sequence of ``(count, size)``: e.g. ``(N + 1, 5), (N + 1,
    5), (N, 4)`` for ``z = [q_0..q_N, dq_0..dq_N, u_0..u_{N-1}]``; entry ``j``
    of the ``i``-th knot of any array gets block ``i``.
    """
    out = []
    for count, size in layout:
        out.append(np.repeat(np.arange(count), size))
    return np.concatenate(out).astype(np.int64)


def greedy_column_coloring(pattern: np.ndarray) -> np.ndarray:
    """Greedy distance-2 colouring of the columns of a boolean ``(m, n)``
    pattern: two columns that share a nonzero row get different colours, so
    ``A @ (sum of unit vectors of one colour)`` recovers every entry of those
    columns directly (``A[i, j] = (A s_{color[j]})[i]``).  Used for the
    Jacobian; the symmetric Hessian takes `greedy_star_coloring`,
    which needs fewer colours.
    Columns are visited in natural order, which for block-banded patterns
    gives about ``(2 * bandwidth + 1) * block size`` colours, independent of
    the number of blocks.  Returns ``color (n,)`` with ``-1`` for empty
    columns."""
    pattern = np.asarray(pattern, bool)
    m, n = pattern.shape
    color = -np.ones(n, np.int64)
    pt = pattern.T.tocsr() if hasattr(pattern, "tocsr") else pattern.T
    rows_of = [np.flatnonzero(pt[j]) for j in range(n)]
    used = [set() for _ in range(m)]
    for j in range(n):
        rj = rows_of[j]
        if rj.size == 0:
            continue
        forbidden = set()
        for r in rj:
            forbidden |= used[r]
        c = 0
        while c in forbidden:
            c += 1
        color[j] = c
        for r in rj:
            used[r].add(c)
    return color


def greedy_star_coloring(pattern: np.ndarray) -> np.ndarray:
    """Greedy star colouring of a symmetric ``(n, n)`` pattern (the
    Lagrangian Hessian's): adjacent columns get different colours and every
    path on four columns uses at least three colours.  Then each nonzero
    ``H[i, j]`` is read directly from one compressed product: from
    ``(H s_{color[j]})[i]`` when ``j`` is the only column of its colour in
    row ``i``, else from ``(H s_{color[i]})[j]`` (symmetry).  Fewer colours
    than the distance-2 colouring (14 against 22 on the gait problem).

    Gebremedhin, Manne, Pothen, "What color is your Jacobian? Graph coloring
    for computing derivatives", SIAM Review 47 (2005), the greedy star
    colouring algorithm; natural order.  Returns ``color (n,)`` with ``-1``
    for empty columns."""
    p = np.asarray(pattern, bool)
    n = p.shape[0]
    if p.shape != (n, n):
        raise ValueError(f"star colouring needs a square pattern, got {p.shape}")
    p = p | p.T
    off = p & ~np.eye(n, dtype=bool)
    nbr = [np.flatnonzero(off[v]) for v in range(n)]
    color = -np.ones(n, np.int64)
    # count[x, c]: neighbours of x coloured c so far (a path v-w-x-y with
    # color[y] == color[w] exists iff count[x, color[w]] >= 2)
    count = np.zeros((n, max(1, n)), np.int64)
    for v in range(n):
        if not p[v].any():
            continue
        forbidden = set(color[nbr[v]][color[nbr[v]] >= 0].tolist())
        for w in nbr[v]:
            xs = nbr[w][nbr[w] != v]
            cx = color[xs]
            colored = cx >= 0
            if color[w] < 0:
                forbidden.update(cx[colored].tolist())
            else:
                forbidden.update(cx[colored & (count[xs, color[w]] >= 2)].tolist())
        c = 0
        while c in forbidden:
            c += 1
        color[v] = c
        count[nbr[v], c] += 1
    return color


def symmetric_recovery(pattern: np.ndarray, color: np.ndarray) -> np.ndarray:
    """Where each entry of a symmetric matrix with ``pattern`` is read from
    its compressed products ``H @ S`` (``S[:, c]`` the indicator of colour
    ``c``): ``(n, n)`` flat indices ``c * n + r`` into ``(H S).T.ravel()``,
    ``n_colors * n`` for entries outside the pattern.  Raises ``ValueError``
    if ``color`` admits no direct recovery of some entry (it is then not a
    star colouring)."""
    p = np.asarray(pattern, bool)
    n = p.shape[0]
    p = p | p.T
    nc = int(color.max(initial=-1)) + 1
    cnt = np.zeros((n, max(nc, 1)), np.int64)
    for c in range(nc):
        cnt[:, c] = (p & (color == c)[None, :]).sum(axis=1)
    i, j = np.nonzero(p)
    if np.any(color[i] < 0) or np.any(color[j] < 0):
        raise ValueError("a column of the pattern has no colour")
    direct = cnt[i, color[j]] == 1  # (H s_color[j])[i] = H[i, j]
    mirror = cnt[j, color[i]] == 1  # (H s_color[i])[j] = H[j, i]
    if not np.all(direct | mirror):
        raise ValueError("the colouring admits no direct recovery of some Hessian entries")
    out = np.full((n, n), nc * n, np.int64)
    out[i, j] = np.where(direct, color[j] * n + i, color[i] * n + j)
    return out


@dataclasses.dataclass(frozen=True, eq=False)
class BlockStructure:
    """Block-tridiagonal-plus-border description of an NLP (x-space).

    Compared and hashed by identity (it is a static jit argument through the
    strategy objects): build it once and reuse it.

    Attributes:
      n, m_eq, m_in: sizes of ``x``, ``eq``, ``ineq``.
      nblocks, bsize, rsize, nborder: ``K``, padded variables per block,
        padded rows per block, number of border variables.
      var_idx: ``(K, bsize)`` index into ``x`` of each block slot (``n`` = pad).
      border_idx: ``(nborder,)`` indices of the border variables.
      row_idx: ``(K, rsize)`` index into ``[eq; ineq]`` of each row slot
        (``m`` = pad).  Row slot ``(k, r)`` touches chain blocks ``k, k+1``.
      jac_pattern, hess_pattern: the x-space patterns it was built from.
      jac_color, hess_color: column colours (``-1``: empty column).
    """

    n: int
    m_eq: int
    m_in: int
    nblocks: int
    bsize: int
    rsize: int
    nborder: int
    var_idx: np.ndarray
    border_idx: np.ndarray
    row_idx: np.ndarray
    jac_pattern: np.ndarray
    hess_pattern: np.ndarray
    jac_color: np.ndarray
    hess_color: np.ndarray

    @property
    def m(self):
        return self.m_eq + self.m_in

    @property
    def n_jac_colors(self):
        return int(self.jac_color.max(initial=-1)) + 1

    @property
    def n_hess_colors(self):
        return int(self.hess_color.max(initial=-1)) + 1

    def __repr__(self):
        return (
            f"BlockStructure(n={self.n}, m_eq={self.m_eq}, m_in={self.m_in}, "
            f"blocks={self.nblocks}x{self.bsize} vars/{self.rsize} rows, "
            f"border={self.nborder}, colors J={self.n_jac_colors} "
            f"H={self.n_hess_colors})"
        )

    # ---- construction -------------------------------------------------
    @classmethod
    def from_patterns(cls, pattern: SparsityPattern, var_block, *, border="auto", max_border=128):
        """Build the structure from a `SparsityPattern` and the block
        index of every variable.

        Args:
          pattern: x-space patterns (see `detect_sparsity`).
          var_block: ``(n,)`` ints, block (e.g. knot) of every variable,
            ``0..K-1``; ``-1`` puts a variable into the border explicitly.
          border: ``"auto"``: variables involved in couplings between chain
            blocks more than one apart (a row or Hessian entry touching
            blocks ``i`` and ``j``, ``|i - j| >= 2``, e.g. periodicity linking
            knot 0 and knot N) are moved to the border by a greedy vertex
            cover.  ``None``: only the ``-1`` variables are border; any such
            coupling raises ``ValueError``.
          max_border: raise ``ValueError`` if the border gets larger.
        """
        jp = np.asarray(pattern.jac, bool)
        hp = np.asarray(pattern.hess, bool)
        me, mi = int(pattern.m_eq), int(pattern.m_in)
        m = me + mi
        vb = np.asarray(var_block)
        if vb.ndim != 1:
            raise ValueError("var_block must be 1-D")
        n = vb.size
        if not np.issubdtype(vb.dtype, np.integer):
            if not np.all(vb == np.round(vb)):
                raise ValueError("var_block must contain integers")
            vb = vb.astype(np.int64)
        vb = vb.astype(np.int64).copy()
        if jp.shape != (m, n):
            raise ValueError(
                f"jacobian pattern has shape {jp.shape}, expected "
                f"({m}, {n}) from m_eq + m_in and var_block"
            )
        if hp.shape != (n, n):
            raise ValueError(f"hessian pattern has shape {hp.shape}, expected ({n}, {n})")
        if np.any(vb < -1):
            raise ValueError("var_block entries must be >= -1 (-1 = border)")
        if not np.any(vb >= 0) and n > 0:
            raise ValueError("var_block puts every variable into the border")
        hp = hp | hp.T
        K = int(vb.max(initial=0)) + 1

        def violations(vb_):
            """Edges (i, j) of chain variables coupled across >= 2 blocks, and
            the offending rows / Hessian entries (for messages)."""
            edges, bad_rows = [], []
            chain = vb_ >= 0
            for r in range(m):
                vs = np.flatnonzero(jp[r] & chain)
                if vs.size < 2:
                    continue
                bs = vb_[vs]
                if bs.max() - bs.min() < 2:
                    continue
                bad_rows.append(r)
                diff = np.abs(bs[:, None] - bs[None, :]) >= 2
                ii, jj = np.nonzero(np.triu(diff))
                edges.extend(zip(vs[ii].tolist(), vs[jj].tolist(), strict=False))
            hi, hj = np.nonzero(np.triu(hp, 1))
            keep = chain[hi] & chain[hj] & (np.abs(vb_[hi] - vb_[hj]) >= 2)
            hi, hj = hi[keep], hj[keep]
            edges.extend(zip(hi.tolist(), hj.tolist(), strict=False))
            return edges, bad_rows, list(zip(hi.tolist(), hj.tolist(), strict=False))

        edges, bad_rows, bad_h = violations(vb)
        if edges and border is None:
            msg = []
            if bad_rows:
                r = bad_rows[0]
                msg.append(
                    f"{len(bad_rows)} constraint row(s) touch variables of blocks "
                    f"more than one apart (first: row {r} touches blocks "
                    f"{sorted(set(vb[jp[r] & (vb >= 0)].tolist()))})"
                )
            if bad_h:
                i, j = bad_h[0]
                msg.append(
                    f"{len(bad_h)} Hessian entries couple blocks more than one "
                    f"apart (first: variables {i} (block {vb[i]}) and {j} "
                    f"(block {vb[j]}))"
                )
            raise ValueError(
                "pattern is not block-tridiagonal for this var_block: "
                + "; ".join(msg)
                + ". Use border='auto' or mark the "
                "coupling variables with var_block = -1."
            )
        if edges:
            if border != "auto":
                raise ValueError("border must be 'auto' or None")
            # Greedy vertex cover of the violation graph (max degree first).
            e = np.unique(np.sort(np.asarray(edges, np.int64), axis=1), axis=0)
            alive = np.ones(len(e), bool)
            while alive.any():
                deg = np.bincount(e[alive].ravel(), minlength=n)
                v = int(np.argmax(deg))
                vb[v] = -1
                alive &= (e[:, 0] != v) & (e[:, 1] != v)
            edges2, _, _ = violations(vb)
            assert not edges2
        border_idx = np.flatnonzero(vb < 0)
        nB = border_idx.size
        if nB > max_border:
            raise ValueError(
                f"the border would need {nB} variables (> max_border={max_border}): "
                f"{len(bad_rows)} rows and {len(bad_h)} Hessian entries couple blocks more "
                "than one apart. The pattern does not look block-tridiagonal for this "
                "var_block (check the variable-to-block assignment)."
            )

        # Variables into blocks (natural order within a block).
        blocks = [np.flatnonzero(vb == k) for k in range(K)]
        b = max(1, max(len(v) for v in blocks))
        var_idx = np.full((K, b), n, np.int64)
        for k, v in enumerate(blocks):
            var_idx[k, : len(v)] = v
        # Rows into blocks.  A row touching chain blocks k and k+1 goes to
        # block k; a row touching only block k may go to k (on its own
        # variables) or k-1 (on its "next" variables): pick the less loaded,
        # to keep the padded rows per block small; rows touching only border
        # variables (or nothing) go to the least loaded block.
        rb = np.zeros(m, np.int64)
        load = np.zeros(K, np.int64)
        single, free = [], []
        for r in range(m):
            bs = vb[jp[r] & (vb >= 0)]
            if bs.size == 0:
                free.append(r)
            elif bs.max() > bs.min():
                assert bs.max() - bs.min() == 1
                rb[r] = bs.min()
                load[rb[r]] += 1
            else:
                single.append((r, int(bs.min())))
        for r, k in single:
            k = k - 1 if (k > 0 and load[k - 1] < load[k]) else k
            rb[r] = k
            load[k] += 1
        for r in free:
            rb[r] = int(np.argmin(load))
            load[rb[r]] += 1
        rows = [np.flatnonzero(rb == k) for k in range(K)]
        R = max(1, max(len(v) for v in rows)) if m else 1
        row_idx = np.full((K, R), m, np.int64)
        for k, v in enumerate(rows):
            row_idx[k, : len(v)] = v

        jc = greedy_column_coloring(jp) if m else -np.ones(n, np.int64)
        hc = greedy_star_coloring(hp)
        return cls(
            n=n,
            m_eq=me,
            m_in=mi,
            nblocks=K,
            bsize=b,
            rsize=R,
            nborder=nB,
            var_idx=var_idx,
            border_idx=border_idx,
            row_idx=row_idx,
            jac_pattern=jp,
            hess_pattern=hp,
            jac_color=jc,
            hess_color=hc,
        )


def block_structure(
    fun, eq, ineq, x0, var_block, args=(), *, border="auto", max_border=128, **detect_kw
) -> BlockStructure:
    """`detect_sparsity` followed by `BlockStructure.from_patterns`."""
    pat = detect_sparsity(fun, eq, ineq, x0, args, **detect_kw)
    return BlockStructure.from_patterns(pat, var_block, border=border, max_border=max_border)
