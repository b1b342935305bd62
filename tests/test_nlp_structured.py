"""Structured (block-tridiagonal + border) derivatives and KKT solver."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbiped  # noqa: F401  (float64)
from jaxbiped.nlp.block_ldl import BlockLDLKKTSolver, row_partition
from jaxbiped.nlp.linalg import DenseDerivatives, DenseKKTSolver, gmres
from jaxbiped.nlp.structured import (
    BlockStructure,
    SparsityPattern,
    StructuredDerivatives,
    StructuredKKTSolver,
    block_structure,
    detect_sparsity,
    greedy_column_coloring,
    greedy_star_coloring,
    stacked_var_block,
    symmetric_recovery,
)


# --------------------------------------------------------------------------
# Problems
# --------------------------------------------------------------------------
def chain_problem(K=7, b=3, seed=0, neg=0.0, dup_row=False, border_var=False):
    """Random nonlinear chain: blocks of ``b`` variables (the last has b - 1),
    2 eq rows per link (k, k+1), 1 ineq row per block, a 'periodicity' row
    linking block 0 and block K-1, optionally a global variable (border) in
    every link and a duplicated eq row (rank-deficient J).  ``neg`` adds
    negative curvature to the objective."""
    rng = np.random.default_rng(seed)
    sizes = [b] * (K - 1) + [b - 1]
    off = np.concatenate([[0], np.cumsum(sizes)])
    nchain = int(off[-1])
    n = nchain + (1 if border_var else 0)
    A = rng.standard_normal((K - 1, 2, b))
    B = rng.standard_normal((K - 1, 2, b))
    Cq = rng.standard_normal((K, b))
    P = rng.standard_normal((2, b))
    Q = rng.standard_normal((K - 1, b, b)) * 0.3

    def blocks(x):
        return jnp.concatenate([x[:nchain], jnp.zeros(K * b - nchain)]).reshape(K, b)

    def glob(x):
        return x[-1] if border_var else 0.0

    def fun(x):
        X = blocks(x)
        U, V = X[:-1], X[1:]
        tot = (
            jnp.sum(U**2)
            + 0.5 * jnp.sum(jnp.sin(U) * jnp.einsum("kij,kj->ki", Q, V))
            + 0.1 * jnp.sum(U**4)
            + jnp.sum(X[-1] ** 2)
            - neg * jnp.sum(x[:nchain] ** 2)
        )
        if border_var:
            tot = tot + (x[-1] - 1.0) ** 2 + 0.1 * x[-1] * jnp.sum(jnp.cos(x[:nchain]))
        return tot

    def eq(x):
        X = blocks(x)
        U, V = X[:-1], X[1:]
        links = (
            jnp.einsum("kri,ki->kr", A, jnp.tanh(U))
            + jnp.einsum("kri,ki->kr", B, V)
            + 0.1 * (U[:, 0] * V[:, 1])[:, None]
            - 0.2
            + 0.3 * glob(x) * jnp.sum(U, axis=1)[:, None]
        ).ravel()
        rows = [links, jnp.atleast_1d(P[0] @ X[0] - P[1] @ jnp.sin(X[-1]) - 0.1)]
        if dup_row:
            rows.append(links[:1])
        return jnp.concatenate(rows)

    def ineq(x):
        return 1.0 - jnp.sum(Cq * blocks(x) ** 2, axis=1)

    x0 = 0.3 * rng.standard_normal(n)
    vb = np.concatenate([np.repeat(np.arange(K), sizes), [-1] * (1 if border_var else 0)])
    return fun, eq, ineq, x0, vb


def pendulum_problem(N=12, h=0.1):
    """Periodic torque-limited pendulum, trapezoid collocation, x = [q, dq, u]
    stacked per knot: q_0..q_N, w_0..w_N, u_0..u_N."""

    def split(x):
        return x[: N + 1], x[N + 1 : 2 * (N + 1)], x[2 * (N + 1) :]

    def acc(q, w, u):
        return -9.81 * jnp.sin(q) - 0.1 * w + u

    def fun(x):
        q, w, u = split(x)
        return jnp.sum(u**2) * h + 0.1 * jnp.sum((q - 0.5 * jnp.cos(jnp.arange(N + 1))) ** 2)

    def eq(x):
        q, w, u = split(x)
        a = acc(q, w, u)
        dq = q[1:] - q[:-1] - 0.5 * h * (w[1:] + w[:-1])
        dw = w[1:] - w[:-1] - 0.5 * h * (a[1:] + a[:-1])
        per = jnp.stack([q[N] - q[0], w[N] - w[0]])
        return jnp.concatenate(
            [jnp.stack([dq, dw], axis=1).ravel(), per, jnp.atleast_1d(q[N // 2] - 0.8)]
        )

    def ineq(x):
        q, w, u = split(x)
        return jnp.concatenate([400.0 - u**2, 1.5 - q[1:N]])

    x0 = jnp.concatenate(
        [0.3 * jnp.sin(jnp.arange(N + 1.0)), 0.1 * jnp.ones(N + 1), jnp.zeros(N + 1)]
    )
    vb = stacked_var_block((N + 1, 1), (N + 1, 1), (N + 1, 1))
    return fun, eq, ineq, np.asarray(x0), vb


def z_functions(fun, eq, ineq, n, mi, rng):
    """The solver's internal z-space functions (scaled rows, slacks)."""
    me = int(jax.eval_shape(eq, jnp.zeros(n)).shape[0])
    Dc = jnp.asarray(rng.uniform(0.5, 2.0, me + mi))
    y = jnp.asarray(rng.standard_normal(me + mi))

    def f(z):
        return 0.7 * fun(z[:n])

    def c(z):
        return Dc * jnp.concatenate([eq(z[:n]), ineq(z[:n]) - z[n:]])

    def lag(z):
        return f(z) + jnp.dot(y, c(z))

    return f, c, lag, me


# --------------------------------------------------------------------------
# Cached cases (each structure / shape compiles once per test run)
# --------------------------------------------------------------------------
PROBLEMS = {
    # neg: negative curvature; dup_row: rank-deficient J
    "chain": lambda: chain_problem(K=7, b=3, neg=2.0, dup_row=True),
    "border": lambda: chain_problem(K=6, b=4, neg=2.0, border_var=True),
    "pendulum": lambda: pendulum_problem(N=10),
}


@functools.cache
def case(kind):
    fun, eq, ineq, x0, vb = PROBLEMS[kind]()
    S = block_structure(fun, eq, ineq, x0, vb, n_points=2)
    rng = np.random.default_rng(0)
    n, mi = S.n, S.m_in
    f, c, lag, me = z_functions(fun, eq, ineq, n, mi, rng)
    z = jnp.asarray(np.concatenate([x0 + 0.2 * rng.standard_normal(n), rng.uniform(0.1, 1, mi)]))
    SD, DD = StructuredDerivatives(S), DenseDerivatives()

    @jax.jit
    def evaluate(z_):
        Js, Hs = SD.jacobian(c, z_), SD.hessian(lag, z_)
        return (
            Js,
            Hs,
            Js._todense(),
            Hs._todense(),
            DD.jacobian(c, z_),
            DD.hessian(lag, z_),
            SD.gradient(f, z_),
            DD.gradient(f, z_),
        )

    return dict(
        S=S,
        SD=SD,
        z=z,
        c=c,
        lag=lag,
        ev=evaluate(z),
        skkt=jax.jit(StructuredKKTSolver().factor_and_solve),
        dkkt=jax.jit(DenseKKTSolver().factor_and_solve),
    )


# --------------------------------------------------------------------------
# Structure and colouring
# --------------------------------------------------------------------------
def test_structure_border_and_colors():
    S = case("chain")["S"]
    # the "periodicity" row links block 0 and block 6: one side -> border
    assert 1 <= S.nborder <= 3
    assert S.nblocks == 7 and S.bsize == 3
    # colours do not grow with the number of blocks
    fun, eq, ineq, x0, vb = chain_problem(K=30, b=3, neg=2.0, dup_row=True)
    S2 = block_structure(fun, eq, ineq, x0, vb, n_points=1)
    assert S2.nborder == S.nborder
    assert S2.n_jac_colors <= S.n_jac_colors + 1
    assert S2.n_hess_colors <= S.n_hess_colors + 1
    assert S2.n_hess_colors <= 3 * 3 + S2.nborder


def test_coloring_is_valid(rng):
    pat = rng.uniform(size=(30, 20)) < 0.15
    col = greedy_column_coloring(pat)
    for c in range(col.max() + 1):
        cols = np.flatnonzero(col == c)
        assert np.all(pat[:, cols].sum(axis=1) <= 1)
    assert np.all((col >= 0) == pat.any(axis=0))


@pytest.mark.parametrize("density", [0.05, 0.15, 0.4])
def test_star_coloring_recovers_symmetric_matrices(rng, density):
    """Every entry of a random symmetric matrix with the pattern is read back
    exactly from its compressed products H @ S, adjacent columns differ in
    colour, and no path on four columns has two colours."""
    n = 40
    pat = rng.uniform(size=(n, n)) < density
    pat = pat | pat.T
    pat[np.arange(n), np.arange(n)] = rng.uniform(size=n) < 0.7
    pat[:, 5] = pat[5, :] = False  # an empty column
    col = greedy_star_coloring(pat)
    assert col[5] == -1 and np.all(col[pat.any(axis=0)] >= 0)
    off = pat & ~np.eye(n, dtype=bool)
    i, j = np.nonzero(off)
    assert np.all(col[i] != col[j])
    for a, b in zip(i, j, strict=False):  # paths a-b-c-d with col[a] == col[c], col[b] == col[d]
        for c in np.flatnonzero(off[b]):
            if c == a or col[c] != col[a]:
                continue
            d = np.flatnonzero(off[c])
            assert not np.any((col[d] == col[b]) & (d != b)), (a, b, c)
    H = np.where(pat, rng.normal(size=(n, n)), 0.0)
    H = np.where(pat, H + H.T, 0.0)
    nc = col.max() + 1
    seeds = (np.arange(nc)[:, None] == col[None, :]).astype(float)  # (nc, n)
    flat = np.concatenate([(seeds @ H).ravel(), [0.0]])  # row c = (H s_c)^T
    rec = flat[symmetric_recovery(pat, col)]
    np.testing.assert_array_equal(rec, H)
    # a colouring with too few colours is refused, not misread
    if off.any():
        with pytest.raises(ValueError, match="no direct recovery"):
            symmetric_recovery(pat, np.where(col >= 0, 0, -1))


def test_strict_border_raises_and_bad_inputs():
    S = case("chain")["S"]
    pat = SparsityPattern(S.jac_pattern, S.hess_pattern, S.m_eq, S.m_in)
    vb = np.concatenate([np.repeat(np.arange(7), 3)[:-1]])
    with pytest.raises(ValueError, match="not block-tridiagonal"):
        BlockStructure.from_patterns(pat, vb, border=None)
    with pytest.raises(ValueError, match="max_border"):
        # a scrambled var_block breaks the chain
        BlockStructure.from_patterns(pat, np.random.default_rng(1).permutation(vb), max_border=2)
    with pytest.raises(ValueError, match="shape"):
        BlockStructure.from_patterns(pat, vb[:-1])
    with pytest.raises(ValueError, match=">= -1"):
        BlockStructure.from_patterns(pat, vb - 5)
    vb2 = vb.copy()
    vb2[vb == 0] = -1  # block 0 explicitly in the border: fits
    S2 = BlockStructure.from_patterns(pat, vb2, border=None)
    assert S2.nborder == 3


def test_stacked_var_block():
    vb = stacked_var_block((3, 2), (2, 1))
    np.testing.assert_array_equal(vb, [0, 0, 1, 1, 2, 2, 0, 1])


# --------------------------------------------------------------------------
# Derivatives against dense autodiff
# --------------------------------------------------------------------------
@pytest.mark.parametrize("kind", list(PROBLEMS))
def test_derivatives_match_dense(kind):
    C = case(kind)
    SD, z = C["SD"], C["z"]
    Js, Hs, Js_d, Hs_d, Jd, Hd, gs, gd = C["ev"]
    np.testing.assert_allclose(Js_d, Jd, atol=1e-12, rtol=1e-10)
    np.testing.assert_allclose(Hs_d, 0.5 * (Hd + Hd.T), atol=1e-11, rtol=1e-9)
    np.testing.assert_allclose(gs, gd)
    rng = np.random.default_rng(3)
    v = jnp.asarray(rng.standard_normal(z.shape[0]))
    w = jnp.asarray(rng.standard_normal(Jd.shape[0]))
    np.testing.assert_allclose(SD.jac_vec(Js, v), Jd @ v, atol=1e-12)
    np.testing.assert_allclose(SD.jac_t_vec(Js, w), Jd.T @ w, atol=1e-12)
    np.testing.assert_allclose(SD.jac_row_max_abs(Js), DenseDerivatives().jac_row_max_abs(Jd))
    # row scaling as done by the solver: Dc[:, None] * J
    np.testing.assert_allclose((w[:, None] * Js).todense(), w[:, None] * Jd, atol=1e-12)


# --------------------------------------------------------------------------
# KKT solve and inertia against the dense solver
# --------------------------------------------------------------------------
def dense_K(Hd, Jd, sigma, dw, dc):
    m = Jd.shape[0]
    W = Hd + jnp.diag(sigma + dw)
    return np.asarray(jnp.block([[W, Jd.T], [Jd, -dc * jnp.eye(m)]]))


def inertia_ok_exact(Kmat, N, m):
    ev = np.linalg.eigvalsh(Kmat)
    return bool(np.sum(ev > 0) == N and np.sum(ev < 0) == m)


def make_indefinite(Hs, S, shift):
    real = jnp.asarray(S.var_idx < S.n, float)  # not on padding slots
    return type(Hs)(
        Hs.Hd - shift * jax.vmap(jnp.diag)(real),
        Hs.Ho,
        Hs.HB,
        Hs.HBB - shift * jnp.eye(S.nborder),
        S,
    )


def kkt_system(kind, seed):
    """Structured and dense J, H of a test problem (the pendulum's positive
    semi-definite Hessian shifted to be indefinite), with random sigma and
    right-hand sides."""
    C = case(kind)
    Js, Hs, Jd = C["ev"][0], C["ev"][1], C["ev"][2]
    if kind == "pendulum":
        Hs = make_indefinite(Hs, C["S"], 3.0)
    Hd = Hs.todense()
    N, m = Hd.shape[0], Jd.shape[0]
    rng = np.random.default_rng(seed)
    sigma = jnp.asarray(rng.uniform(0, 0.5, N))
    r_x = jnp.asarray(rng.standard_normal(N))
    r_c = jnp.asarray(rng.standard_normal(m))
    return Js, Hs, Jd, Hd, sigma, r_x, r_c


@pytest.mark.parametrize("elimination", ["sequential", "cyclic"])
@pytest.mark.parametrize("kind", list(PROBLEMS))
def test_kkt_solve_and_inertia_match_dense(kind, elimination):
    """Solutions agree with the dense solver and with numpy; the inertia flag
    agrees with the exact eigenvalue count, False for small delta_w (H is
    indefinite) and True for large delta_w. Both chain eliminations (the
    chains have 6 to 11 blocks: the cyclic one pads them to a power of two)."""
    C = case(kind)
    skkt = (
        C["skkt"]
        if elimination == "sequential"
        else jax.jit(StructuredKKTSolver(elimination=elimination).factor_and_solve)
    )
    Js, Hs, Jd, Hd, sigma, r_x, r_c = kkt_system(kind, seed=5)
    N, m = Hd.shape[0], Jd.shape[0]
    flags = []
    for dw in [0.0, 0.1, 1.0, 3.0, 10.0, 100.0]:
        for dc in [1e-8, 1e-4, 1.0]:
            (dx, dy), ok = skkt(Hs, Js, sigma, dw, dc, r_x, r_c)
            (dx0, dy0), ok0 = C["dkkt"](Hd, Jd, sigma, dw, dc, r_x, r_c)
            Km = dense_K(Hd, Jd, sigma, dw, dc)
            assert bool(ok) == inertia_ok_exact(Km, N, m) == bool(ok0), (dw, dc)
            flags.append(bool(ok))
            if ok:
                rhs = np.concatenate([r_x, r_c])
                ref = np.linalg.lstsq(Km, rhs, rcond=None)[0]
                res = Km @ np.concatenate([dx, dy]) - rhs
                assert np.max(np.abs(res)) < 1e-7 * (1 + np.max(np.abs(ref))), (dw, dc)
                np.testing.assert_allclose(
                    dx, dx0, rtol=1e-6, atol=1e-7 * (1 + np.max(np.abs(dx0)))
                )
    assert not flags[0] and flags[-1]


@pytest.mark.parametrize(
    "field, value",
    [
        ("elimination", "nested"),
        ("krylov_steps", -1),
        ("krylov_steps", 2.5),
        ("krylov_tol", -1e-12),
        ("krylov_tol", "tight"),
        ("krylov_steps", True),
        ("precond_delta_c", 0.0),
        ("refinement_steps", -1),
        ("refinement_tol", float("nan")),
    ],
)
def test_bad_kkt_solver_field_raises(field, value):
    with pytest.raises(ValueError, match=field):
        StructuredKKTSolver(**{field: value})


def test_kkt_H_none_multiplier_estimate():
    """H = None (the solver's least-squares multiplier estimate) on the
    rank-deficient chain problem."""
    C = case("chain")
    Js, Jd = C["ev"][0], C["ev"][2]
    N, m = Jd.shape[1], Jd.shape[0]
    g = jnp.asarray(np.random.default_rng(1).standard_normal(N))
    fs, oks = jax.jit(StructuredKKTSolver().factor)(None, Js, jnp.zeros(N), 1.0, 1e-8)
    fd, okd = DenseKKTSolver().factor(None, Jd, jnp.zeros(N), 1.0, 1e-8)
    assert bool(oks) and bool(okd)
    _, ys = jax.jit(StructuredKKTSolver().solve)(fs, -g, jnp.zeros(m))
    _, yd = DenseKKTSolver().solve(fd, -g, jnp.zeros(m))
    # y is not unique (duplicated row); J^T y is
    np.testing.assert_allclose(Jd.T @ ys, Jd.T @ yd, rtol=1e-6, atol=1e-8)


def test_slack_zero_pivot_detected():
    """An inequality row with zero slack coefficient and zero slack weight
    makes K singular: the flag must be False."""
    C = case("border")
    S = C["S"]
    Js, Hs, Jd = C["ev"][0], C["ev"][1], C["ev"][2]
    N = Jd.shape[1]
    Js0 = type(Js)(Js.Ja, Js.Jb, Js.JB, Js.d.at[S.m_eq].set(0.0), S)
    sigma = jnp.ones(N).at[S.n].set(0.0)
    r_x, r_c = jnp.ones(N), jnp.ones(Jd.shape[0])
    _, ok = C["skkt"](Hs, Js0, sigma, 100.0, 1e-6, r_x, r_c)
    assert bool(ok)  # dw > 0 makes the slack pivot positive again
    _, ok = C["skkt"](Hs, Js0, sigma, 0.0, 1e-6, r_x, r_c)
    assert not bool(ok)


# --------------------------------------------------------------------------
# The unreduced block LDL^T
# --------------------------------------------------------------------------
def eigen_counts(Kmat, tol=1e-12):
    ev = np.linalg.eigvalsh(Kmat)
    small = np.abs(ev) <= tol * max(1.0, np.max(np.abs(ev)))
    return [int(np.sum((ev > 0) & ~small)), int(np.sum((ev < 0) & ~small)), int(np.sum(small))]


@functools.cache
def block_ldl():
    K = BlockLDLKKTSolver()

    @jax.jit
    def run(H, J, sigma, dw, dc, r_x, r_c):
        fac, ok = K.factor(H, J, sigma, dw, dc)
        return K.solve(fac, r_x, r_c), ok, K.inertia(fac)

    return run


@pytest.mark.parametrize("kind", list(PROBLEMS))
def test_block_ldl_inertia_and_solve_match_dense(kind):
    """The three eigenvalue counts equal numpy's on every instance, including
    indefinite ones (small delta_w), a large delta_c, and the chain's
    rank-deficient Jacobian; the flag is True exactly when they are
    (N, m, 0); every nonsingular system is solved to round-off, whatever its
    inertia."""
    Js, Hs, Jd, Hd, sigma, r_x, r_c = kkt_system(kind, seed=5)
    N, m = Hd.shape[0], Jd.shape[0]
    flags = []
    for dw in [0.0, 0.1, 1.0, 3.0, 10.0, 100.0]:
        for dc in [1e-8, 1e-4, 1.0]:
            (dx, dy), ok, counts = block_ldl()(Hs, Js, sigma, dw, dc, r_x, r_c)
            Km = dense_K(Hd, Jd, sigma, dw, dc)
            want = eigen_counts(Km)
            assert list(np.asarray(counts)) == want, (dw, dc)
            assert bool(ok) == (want == [N, m, 0]), (dw, dc)
            flags.append(bool(ok))
            rhs = np.concatenate([r_x, r_c])
            ref = np.linalg.solve(Km, rhs)
            res = Km @ np.concatenate([dx, dy]) - rhs
            assert np.max(np.abs(res)) < 1e-8 * (1 + np.max(np.abs(ref))), (dw, dc)
    assert not flags[0] and flags[-1]


def test_block_ldl_counts_a_singular_system():
    """A variable that no row and no curvature touches (H = 0, sigma = 0 on
    it, delta_w = 0) makes K singular: one zero eigenvalue, flag False."""
    C = case("pendulum")
    S = C["S"]
    Js, Jd = C["ev"][0], C["ev"][2]
    k, j = 4, 1  # block 4, slot 1: a variable inside the chain
    v = int(S.var_idx[k, j])
    Js0 = type(Js)(Js.Ja.at[k, :, j].set(0.0), Js.Jb.at[k - 1, :, j].set(0.0), Js.JB, Js.d, S)
    Jd0 = Jd.at[:, v].set(0.0)
    N, m = Jd.shape[1], Jd.shape[0]
    sigma = jnp.ones(N).at[v].set(0.0)
    r_x, r_c = jnp.ones(N), jnp.ones(m)
    _, ok, counts = block_ldl()(None, Js0, sigma, 0.0, 1e-6, r_x, r_c)
    want = eigen_counts(dense_K(jnp.zeros((N, N)), Jd0, sigma, 0.0, 1e-6))
    assert want[2] == 1
    assert list(np.asarray(counts)) == want and not bool(ok)


@pytest.mark.parametrize("kind", list(PROBLEMS))
def test_block_ldl_row_partition(kind):
    """Every equality row is kept in exactly one chain block or moved to the
    border; no block keeps more rows than it has variables."""
    S = case(kind)["S"]
    kept, border = row_partition(S)
    rows = np.concatenate(kept + [border])
    np.testing.assert_array_equal(np.sort(rows), np.arange(S.m_eq))
    for k, r in enumerate(kept):
        assert r.size <= int(np.sum(S.var_idx[k] < S.n))
        assert np.all(S.jac_pattern[np.ix_(r, S.var_idx[k][S.var_idx[k] < S.n])].any(axis=1))


@pytest.mark.parametrize(
    "field, value", [("refinement_steps", -1), ("refinement_tol", -1.0), ("zero_tol", "tiny")]
)
def test_bad_block_ldl_field_raises(field, value):
    with pytest.raises(ValueError, match=field):
        BlockLDLKKTSolver(**{field: value})


# --------------------------------------------------------------------------
# End to end: the interior-point solver with the structured strategies
# --------------------------------------------------------------------------
def test_minimize_structured_equals_dense():
    from jaxbiped.nlp import SolverOptions, minimize

    fun, eq, ineq, x0, vb = pendulum_problem(N=10)
    S = case("pendulum")["S"]
    x0 = jnp.asarray(x0)
    rd = minimize(fun, x0, eq=eq, ineq=ineq)
    opts = SolverOptions(derivatives=StructuredDerivatives(S), kkt_solver=StructuredKKTSolver())
    rs = minimize(fun, x0, eq=eq, ineq=ineq, options=opts)
    assert bool(rd.converged) and bool(rs.converged)
    assert int(rs.iterations) == int(rd.iterations)
    np.testing.assert_allclose(rs.x, rd.x, atol=1e-8)
    np.testing.assert_allclose(rs.fun, rd.fun, rtol=1e-10)
    np.testing.assert_allclose(rs.multipliers.eq, rd.multipliers.eq, atol=1e-6)
    # the unreduced block LDL^T reaches the same optimum
    opts = SolverOptions(derivatives=StructuredDerivatives(S), kkt_solver=BlockLDLKKTSolver())
    rb = minimize(fun, x0, eq=eq, ineq=ineq, options=opts)
    assert bool(rb.converged)
    np.testing.assert_allclose(rb.x, rd.x, atol=1e-7)
    np.testing.assert_allclose(rb.multipliers.eq, rd.multipliers.eq, atol=1e-5)


def test_hessian_pattern_from_jacobian_is_superset():
    fun, eq, ineq, x0, vb = PROBLEMS["border"]()
    S = case("border")["S"]
    pat = detect_sparsity(fun, eq, ineq, x0, n_points=1, hessian="from_jacobian")
    assert np.all(pat.hess[S.hess_pattern])
    np.testing.assert_array_equal(pat.jac, S.jac_pattern)
    S2 = BlockStructure.from_patterns(pat, vb)
    C = case("border")
    Hs2 = jax.jit(lambda z: StructuredDerivatives(S2).hessian(C["lag"], z))(C["z"])
    np.testing.assert_allclose(Hs2.todense(), C["ev"][3], atol=1e-11)


@pytest.mark.parametrize("jb_, hb", [(2, 1), (3, 2), (5, 4)])
def test_sequential_seed_batches_match(jb_, hb):
    # batch sizes that do not divide the number of seeds are padded
    C = case("border")
    S = C["S"]
    D = StructuredDerivatives(S, jvp_batch=jb_, hvp_batch=hb)
    J, H = jax.jit(lambda z: (D.jacobian(C["c"], z), D.hessian(C["lag"], z)))(C["z"])
    np.testing.assert_allclose(J.todense(), C["ev"][4], atol=1e-12)
    np.testing.assert_allclose(H.todense(), C["ev"][3], atol=1e-12)
    if jb_ == 3:
        assert (S.n_jac_colors + 1) % jb_ or S.n_hess_colors % hb, "no padded case covered"


def test_structured_implicit_tangent_matches_pinv_and_finite_differences():
    """The "kkt" tangent (barrier KKT system through the block factorisation,
    GMRES on the unregularised matrix) against the dense active-set
    pseudo-inverse and central differences of re-solves, on the pendulum
    with its mid-knot target angle as the parameter and a torque bound u <= 8
    that is active at some knots (the unbounded optimum peaks at 9.4)."""
    from jaxbiped.nlp import SolverOptions, minimize

    fun, eq, ineq, x0, vb = pendulum_problem(N=10)
    S = case("pendulum")["S"]
    me = int(jax.eval_shape(eq, jnp.asarray(x0)).shape[0])
    shift = jnp.zeros(me).at[-1].set(1.0)
    # same Jacobian pattern as `eq`: only the constant of the last row moves
    eq_p = lambda x, p: eq(x) + (0.8 - p) * shift  # noqa: E731
    f_p = lambda x, p: fun(x)  # noqa: E731
    in_p = lambda x, p: ineq(x)  # noqa: E731
    kkt = SolverOptions(derivatives=StructuredDerivatives(S), kkt_solver=StructuredKKTSolver())
    assert kkt.implicit_diff == "auto"  # resolves to "kkt" with the structured solver
    pinv = SolverOptions(implicit_diff="pinv")

    n = x0.shape[0]
    upper = jnp.full(n, jnp.inf).at[2 * 11 :].set(8.0)

    def xstar(p, opts):
        r = minimize(f_p, jnp.asarray(x0), eq=eq_p, ineq=in_p, upper=upper, args=(p,), options=opts)
        return r.x, r.converged, r.multipliers.upper

    p0 = 0.8
    x, ok, lam = xstar(p0, kkt)
    assert bool(ok)
    assert int(jnp.sum(lam > 1e-3)) >= 2  # active bounds take part
    d_kkt = jax.jacfwd(lambda p: xstar(p, kkt)[0])(p0)
    d_pinv = jax.jacfwd(lambda p: xstar(p, pinv)[0])(p0)
    h = 1e-5
    fd = (xstar(p0 + h, kkt)[0] - xstar(p0 - h, kkt)[0]) / (2 * h)
    assert float(jnp.max(jnp.abs(d_kkt))) > 0.1
    # the barrier system holds an active bound through Sigma ~ z^2 / mu, not
    # exactly: its tangent moves by ~1e-7 there (pinv: 0)
    np.testing.assert_allclose(d_kkt, d_pinv, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(d_kkt, fd, rtol=1e-4, atol=1e-6)


def test_gmres_solves_and_stops_once_converged():
    """linalg.gmres on a nonsymmetric matrix with three distinct eigenvalues,
    where GMRES is exact after three steps: with rtol > 0 it stops there
    (three products with A), with rtol = 0 it takes every step of the cycle;
    both return the solution."""
    rng = np.random.default_rng(3)
    n, k = 12, 10
    P = rng.normal(size=(n, n)) + 3 * np.eye(n)
    A = P @ np.diag(rng.choice([1.0, 2.0, 5.0], size=n)) @ np.linalg.inv(P)
    b = rng.normal(size=n)
    ref = np.linalg.solve(A, b)
    for rtol, expect in [(1e-10, lambda c: c == 3), (0.0, lambda c: c >= k)]:
        count = []

        def mv(v):
            jax.debug.callback(lambda: count.append(1))
            return jnp.asarray(A) @ v

        d = jax.jit(lambda b: gmres(mv, lambda v: v, b, k, rtol=rtol))(jnp.asarray(b))
        jax.effects_barrier()
        np.testing.assert_allclose(d, ref, rtol=1e-9, atol=1e-9)
        assert expect(len(count)), (rtol, len(count))


@pytest.mark.parametrize("kind", ["border", "pendulum"])
@pytest.mark.parametrize("tol", [0.0, 1e-12])
def test_krylov_kkt_solve_matches_the_system_asked_for(kind, tol):
    """StructuredKKTSolver(krylov_steps=k): the factor is built with delta_c
    raised to precond_delta_c, GMRES solves the system with the delta_c asked
    for; its residual there, its inertia flag and its solution match the
    exact ones."""
    Js, Hs, Jd, Hd, sigma, r_x, r_c = kkt_system(kind, seed=7)
    N, m = Hd.shape[0], Jd.shape[0]
    solve = jax.jit(StructuredKKTSolver(krylov_steps=10, krylov_tol=tol).factor_and_solve)
    for dw, dc in [(100.0, 1e-13), (100.0, 1e-10), (10.0, 1e-4), (0.0, 1e-12)]:
        (dx, dy), ok = solve(Hs, Js, sigma, dw, dc, r_x, r_c)
        Km = dense_K(Hd, Jd, sigma, dw, dc)
        # raising delta_c only makes the condensed matrix more definite, so a
        # successful factor still certifies the inertia of the system asked for
        assert (not bool(ok)) or inertia_ok_exact(Km, N, m), (dw, dc)
        if ok:
            rhs = np.concatenate([r_x, r_c])
            ref = np.linalg.solve(Km, rhs)
            res = Km @ np.concatenate([dx, dy]) - rhs
            assert np.max(np.abs(res)) < 1e-9 * (1 + np.max(np.abs(ref))), (dw, dc)
            np.testing.assert_allclose(
                np.concatenate([dx, dy]), ref, rtol=1e-6, atol=1e-8 * (1 + np.max(np.abs(ref)))
            )
    assert bool(solve(Hs, Js, sigma, 100.0, 1e-13, r_x, r_c)[1])
