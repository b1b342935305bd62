"""Inertia correction of the Newton system (jaxbiped.nlp.ipm.direction)."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxbiped.nlp import DenseKKTSolver, DenseLUKKTSolver, SolverOptions
from jaxbiped.nlp.block_ldl import DenseLDLKKTSolver
from jaxbiped.nlp.ipm.direction import inertia_correction

OPT = SolverOptions()


def _inertia(H, J, sigma, dw, dc):
    m = J.shape[0]
    K = np.block([[H + np.diag(sigma + dw), J.T], [J, -dc * np.eye(m)]])
    ev = np.linalg.eigvalsh(K)
    tol = 1e-10 * np.max(np.abs(ev))
    return int(np.sum(ev > tol)), int(np.sum(ev < -tol)), int(np.sum(np.abs(ev) <= tol))


def _indefinite(seed, n=6, m=2, neg=2.0):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    ev = np.concatenate([[-neg], rng.uniform(0.1, 3.0, n - 1)])
    H = Q @ np.diag(ev) @ Q.T
    J = rng.normal(size=(m, n))
    return H, J


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("dw_last", [0.0, 1e-3])
def test_correction_yields_the_wanted_inertia(seed, dw_last):
    H, J = _indefinite(seed)
    n, m = H.shape[0], J.shape[0]
    sigma, dc = np.zeros(n), 1e-8
    # the matrix as given lacks the wanted inertia (n, m, 0) ...
    assert _inertia(H, J, sigma, 0.0, dc) != (n, m, 0)
    dw, _, ok = inertia_correction(
        DenseKKTSolver(),
        OPT,
        jnp.asarray(H),
        jnp.asarray(J),
        jnp.asarray(sigma),
        dc,
        jnp.asarray(0.0),
        jnp.asarray(dw_last),
        jnp.asarray(False),
    )
    # ... and the corrected one has it
    assert bool(ok) and float(dw) > 0
    assert _inertia(H, J, sigma, float(dw), dc) == (n, m, 0)
    # the first perturbation tried: delta_w_0, or a third of the last one
    first = OPT.delta_w_0 if dw_last == 0 else max(OPT.delta_w_min, dw_last / 3)
    growth = 100.0 if dw_last == 0 else 8.0
    k = np.log(float(dw) / first) / np.log(growth)
    assert k == pytest.approx(round(k), abs=1e-9) and round(k) >= 0


def test_no_perturbation_when_the_inertia_is_right():
    rng = np.random.default_rng(7)
    A = rng.normal(size=(5, 5))
    H, J = A @ A.T + np.eye(5), rng.normal(size=(3, 5))
    dw, _, ok = inertia_correction(
        DenseKKTSolver(),
        OPT,
        jnp.asarray(H),
        jnp.asarray(J),
        jnp.zeros(5),
        1e-8,
        jnp.asarray(0.0),
        jnp.asarray(0.0),
        jnp.asarray(False),
    )
    assert bool(ok) and float(dw) == 0.0


def test_gives_up_beyond_delta_w_max():
    H, J = _indefinite(0, neg=1e6)
    opt = SolverOptions(delta_w_max=1.0)
    dw, _, ok = inertia_correction(
        DenseKKTSolver(),
        opt,
        jnp.asarray(H),
        jnp.asarray(J),
        jnp.zeros(6),
        1e-8,
        jnp.asarray(0.0),
        jnp.asarray(0.0),
        jnp.asarray(False),
    )
    assert not bool(ok) and float(dw) > opt.delta_w_max


def test_idle_factors_once():
    H, J = _indefinite(1)
    dw, _, ok = inertia_correction(
        DenseKKTSolver(),
        OPT,
        jnp.asarray(H),
        jnp.asarray(J),
        jnp.zeros(6),
        1e-8,
        jnp.asarray(0.0),
        jnp.asarray(0.0),
        jnp.asarray(True),
    )
    assert float(dw) == 0.0 and not bool(ok)


def _solve_residual(solver, H, J, dc, rhs_x, rhs_c, dw=0.0):
    n, m = H.shape[0], J.shape[0]
    fac, ok = solver.factor(jnp.asarray(H), jnp.asarray(J), jnp.zeros(n), dw, dc)
    dx, dy = solver.solve(fac, jnp.asarray(rhs_x), jnp.asarray(rhs_c))
    K = np.block([[H + dw * np.eye(n), J.T], [J, -dc * np.eye(m)]])
    d = np.concatenate([np.asarray(dx), np.asarray(dy)])
    exact = np.linalg.solve(K, np.concatenate([rhs_x, rhs_c]))
    return bool(ok), np.max(np.abs(d - exact)) / np.max(np.abs(exact))


def _stiff(seed):
    """A positive definite H, Jacobian entries of a few hundred, and a
    right-hand side."""
    rng = np.random.default_rng(seed)
    n, m = 9, 6
    A = rng.normal(size=(n, n))
    H = A @ A.T / n + 1e-3 * np.eye(n)
    return H, 300.0 * rng.normal(size=(m, n)), rng.normal(size=n), rng.normal(size=m)


@pytest.mark.parametrize("seed", range(3))
def test_unreduced_lu_solves_where_the_condensed_refinement_stalls(seed):
    """With Jacobian entries of a few hundred and delta_c = 1e-9 the
    condensed matrix has a condition number near 1e17: the refined condensed
    solve keeps an error of order one, the LU of the unreduced matrix (whose
    condition number here is near 1e5) solves it to round-off. Both report
    the inertia (n, m, 0) of a positive definite H."""
    H, J, rx, rc = _stiff(seed)
    ok_c, err_c = _solve_residual(DenseKKTSolver(), H, J, 1e-9, rx, rc)
    ok_lu, err_lu = _solve_residual(DenseLUKKTSolver(), H, J, 1e-9, rx, rc)
    assert ok_c and ok_lu
    assert err_lu < 1e-9 and err_c > 1e3 * err_lu, (err_lu, err_c)


def test_unreduced_lu_counts_a_singular_matrix_as_wrong_inertia():
    """W = 0 with fewer independent constraints than variables is singular
    (the multiplier estimate's matrix before delta_w): the condensed
    Cholesky can pass it with a round-off pivot, the LU's pivot test does
    not, and the inertia correction then finds a delta_w with the right
    inertia."""
    rng = np.random.default_rng(1)  # one the condensed Cholesky passes
    n, m = 4, 2
    H, J = np.zeros((n, n)), rng.normal(size=(m, n))
    _, ok = DenseKKTSolver().factor(jnp.asarray(H), jnp.asarray(J), jnp.zeros(n), 0.0, 1e-8)
    assert bool(ok)
    fac, ok = DenseLUKKTSolver().factor(jnp.asarray(H), jnp.asarray(J), jnp.zeros(n), 0.0, 1e-8)
    assert not bool(ok)
    dw, _, ok = inertia_correction(
        DenseLUKKTSolver(),
        OPT,
        jnp.asarray(H),
        jnp.asarray(J),
        jnp.zeros(n),
        1e-8,
        jnp.asarray(0.0),
        jnp.asarray(0.0),
        jnp.asarray(False),
    )
    assert bool(ok) and _inertia(H, J, np.zeros(n), float(dw), 1e-8) == (n, m, 0)


@pytest.mark.parametrize("seed", range(3))
def test_dense_ldl_solves_where_the_condensed_refinement_stalls(seed):
    """The system of the LU test above: the unreduced LDL^T, which condenses
    nothing, solves it to round-off too."""
    H, J, rx, rc = _stiff(seed)
    ok, err = _solve_residual(DenseLDLKKTSolver(), H, J, 1e-9, rx, rc)
    assert ok and err < 1e-9, err


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("dw", [0.0, 1.0, 10.0])
def test_dense_ldl_counts_the_inertia(seed, dw):
    """Its (positive, negative, zero) counts equal numpy's eigenvalue counts,
    with a negative curvature that delta_w may or may not cover, a
    duplicated constraint row, and W = 0 (singular); the flag is True exactly
    when the counts are (n, m, 0); nonsingular systems solve to round-off."""
    rng = np.random.default_rng(seed)
    H, J = _indefinite(seed, n=7, m=3, neg=3.0)
    cases = [(H, J, 1e-8), (H, np.concatenate([J, J[:1]]), 1e-4), (np.zeros((7, 7)), J, 1e-8)]
    for Hc, Jc, dc in cases:
        n, m = Hc.shape[0], Jc.shape[0]
        K = DenseLDLKKTSolver()
        fac, ok = K.factor(jnp.asarray(Hc), jnp.asarray(Jc), jnp.zeros(n), dw, dc)
        want = _inertia(Hc, Jc, np.zeros(n), dw, dc)
        assert tuple(int(v) for v in K.inertia(fac)) == want, (dw, dc)
        assert bool(ok) == (want == (n, m, 0))
        if want[2] == 0:
            rx, rc = rng.normal(size=n), rng.normal(size=m)
            _, err = _solve_residual(K, Hc, Jc, dc, rx, rc, dw=dw)
            assert err < 1e-8, (dw, dc, err)


def test_dense_ldl_without_rows_and_with_too_many():
    H, _ = _indefinite(0, n=5, m=1, neg=1.0)
    K = DenseLDLKKTSolver()
    fac, ok = K.factor(jnp.asarray(H), jnp.zeros((0, 5)), jnp.zeros(5), 0.0, 1e-8)
    assert tuple(int(v) for v in K.inertia(fac)) == (4, 1, 0) and not bool(ok)
    with pytest.raises(ValueError, match="at most as many constraint rows"):
        K.factor(jnp.asarray(H), jnp.ones((6, 5)), jnp.zeros(5), 0.0, 1e-8)
