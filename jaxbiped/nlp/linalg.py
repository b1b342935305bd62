"""Pluggable linear algebra and derivative evaluation of the NLP solver.

The interior-point loop never touches a matrix itself: it asks a
*derivative evaluator* (`AbstractDerivatives`) for the Jacobian ``J``
and the Lagrangian Hessian ``H``, in whatever format the evaluator likes,
and hands them, unchanged, to a *KKT solver* (`AbstractKKTSolver`).
A structured pair (e.g. block-tridiagonal for collocation,
`structured`) plugs in by subclassing both and passing instances via
``SolverOptions(kkt_solver=..., derivatives=...)``.  They are equinox
Modules whose fields are static configuration: they are static arguments
of the jit, so they must be hashable, and equal instances share the
compiled solver.

Why the inertia test is a Cholesky: for ``delta_c > 0``, ``K`` is congruent
to ``blockdiag(W + J^T J / delta_c, -delta_c I)`` with ``W = H + diag(sigma)
+ delta_w I`` (block elimination of the (2,2) block), so by Sylvester's law
of inertia ``K`` has inertia ``(n, m, 0)`` iff the condensed matrix
``W + J^T J / delta_c`` is positive definite, i.e. iff its Cholesky
factorisation succeeds (JAX returns NaNs on failure, which we test).  This
holds for rank-deficient ``J`` (duplicated constraints) because ``delta_c > 0``
always.  The condensed solve is ill-conditioned when ``delta_c`` is tiny, so
``solve`` applies iterative refinement on the *unreduced* system, which
converges while ``eps * cond(condensed)`` << 1; `DenseLUKKTSolver` factors
the unreduced matrix itself, for problems where it does not.
"""

from __future__ import annotations

import abc
import dataclasses
import functools

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax

from ._scope import part

EPS = float(jnp.finfo(jnp.float64).eps)
TINY = float(jnp.finfo(jnp.float64).tiny)


class _Strategy(eqx.Module):
    """Common base: a one-line repr of the configuration fields."""

    def __repr__(self):
        fields = ", ".join(f"{f.name}={getattr(self, f.name)!r}" for f in dataclasses.fields(self))
        return f"{type(self).__name__}({fields})"


class AbstractDerivatives(_Strategy):
    """Evaluates the derivatives the interior-point loop needs.

    ``z`` is the solver's variable ``(x, s)`` (slacks last), shape ``(N,)``.
    ``J`` and ``H`` may be any pytree the paired `AbstractKKTSolver`
    consumes; the loop forms ``J^T w`` and ``J v`` only through
    `jac_t_vec` / `jac_vec`, so a structured format never needs
    to be densified.  The ``value_and_*`` methods also return the value,
    which the forward or reverse pass computes anyway: the loop takes its
    function values from them, so no separate copy of ``f`` and ``c`` is
    compiled.
    """

    def gradient(self, f, z):
        """``grad f(z)``, shape ``(N,)``."""
        return self.value_and_gradient(f, z)[1]

    @abc.abstractmethod
    def value_and_gradient(self, f, z):
        """``(f(z), grad f(z))``: a scalar and an ``(N,)`` array."""

    def jacobian(self, c, z):
        """The Jacobian ``J`` of ``c`` at ``z`` (``(m, N)`` rows, any format)."""
        return self.value_and_jacobian(c, z)[1]

    @abc.abstractmethod
    def value_and_jacobian(self, c, z):
        """``(c(z), J)`` with ``c(z)`` of shape ``(m,)``."""

    @abc.abstractmethod
    def hessian(self, lag, z):
        """Hessian ``H`` of the scalar Lagrangian ``lag(z) = f(z) + y . c(z)``."""

    @abc.abstractmethod
    def hess_vec(self, H, v):
        """``H v``, shape ``(N,)``."""

    @abc.abstractmethod
    def jac_vec(self, J, v):
        """``J v``, shape ``(m,)``."""

    @abc.abstractmethod
    def jac_t_vec(self, J, w):
        """``J^T w``, shape ``(N,)``."""

    @abc.abstractmethod
    def jac_row_max_abs(self, J):
        """``max_j |J_ij|`` per row, shape ``(m,)`` (gradient-based scaling)."""


class AbstractKKTSolver(_Strategy):
    """Factors and solves the regularised quasi-definite KKT matrix::

        K = [[H + diag(sigma) + delta_w I,  J^T      ],
             [J,                            -delta_c I]]

    with ``H`` in the paired evaluator's format or ``None`` (zero; used by
    restoration and the multiplier estimate), ``J`` ``(m, N)``, ``sigma
    (N,) >= 0`` and scalars ``delta_w >= 0``, ``delta_c > 0``.
    """

    @abc.abstractmethod
    def factor(self, H, J, sigma, delta_w, delta_c):
        """``(fac, inertia_ok)``: ``fac`` any pytree, kept finite even when the
        factorisation fails; ``inertia_ok`` a bool scalar, True iff ``K`` has
        inertia ``(N, m, 0)``."""

    @abc.abstractmethod
    def solve(self, fac, r_x, r_c):
        """``(dx, dy) = K^{-1} [r_x; r_c]``."""

    def prepare(self, H, J, sigma, delta_c):
        """The part of `factor`'s work that does not depend on ``delta_w``,
        done once before the inertia correction tries several ``delta_w``
        (any pytree; the default keeps the arguments)."""
        return (H, J, sigma, delta_c)

    def factor_prepared(self, prep, delta_w):
        """`factor` from `prepare`'s result: ``(fac, inertia_ok)``."""
        H, J, sigma, delta_c = prep
        return self.factor(H, J, sigma, delta_w, delta_c)

    def factor_and_solve(self, H, J, sigma, delta_w, delta_c, r_x, r_c):
        """``(solve(factor(...)[0], r_x, r_c), inertia_ok)``."""
        fac, ok = self.factor(H, J, sigma, delta_w, delta_c)
        return self.solve(fac, r_x, r_c), ok


class DenseDerivatives(AbstractDerivatives):
    """Dense derivatives by JAX autodiff (``jax.grad/jacfwd/hessian``)."""

    @part("gradient")
    def gradient(self, f, x):
        return jax.grad(f)(x)

    @part("gradient")
    def value_and_gradient(self, f, x):
        return jax.value_and_grad(f)(x)

    @part("jacobian")
    def jacobian(self, c, x):
        return jax.jacfwd(c)(x)

    @part("jacobian")
    def value_and_jacobian(self, c, x):
        # jacfwd's own pushforward, keeping the primal it computes anyway
        v, J = jax.vmap(lambda t: jax.jvp(c, (x,), (t,)), out_axes=(None, 1))(
            jnp.eye(x.shape[0], dtype=x.dtype)
        )
        return v, J

    @part("hessian")
    def hessian(self, lag, x):
        return jax.hessian(lag)(x)

    def hess_vec(self, H, v):
        return H @ v

    def jac_vec(self, J, v):
        return J @ v

    def jac_t_vec(self, J, w):
        return J.T @ w

    def jac_row_max_abs(self, J):
        # Used for IPOPT's gradient-based constraint scaling.
        return jnp.max(jnp.abs(J), axis=1, initial=0.0)


def _dense_w(H, sigma, delta_w):
    """``W = H + diag(sigma) + delta_w I`` (``H`` None: no Hessian term)."""
    W = jnp.diag(sigma + delta_w)
    return W if H is None else W + H


def _refined(inner, steps, W, J, dc, r_x, r_c):
    """``inner(r_x, r_c)``, then `steps` rounds of iterative refinement with
    the residual of the unreduced quasi-definite system
    ``[[W, J^T], [J, -dc I]] (dx, dy) = (r_x, r_c)``."""

    def refine(_, d):
        dx, dy = d
        e_x = r_x - (W @ dx + J.T @ dy)
        e_c = r_c - (J @ dx - dc * dy)
        cx, cy = inner(e_x, e_c)
        return dx + cx, dy + cy

    return jax.lax.fori_loop(0, steps, refine, inner(r_x, r_c))


class DenseKKTSolver(AbstractKKTSolver):
    """Dense Cholesky of the condensed matrix plus iterative refinement.

    Cost per factorisation ``O(n^3 + m n^2)``; fine up to ~10^3 variables.
    """

    refinement_steps: int = eqx.field(default=3, static=True)

    @part("kkt_factor")
    def factor(self, H, J, sigma, delta_w, delta_c):
        n = sigma.shape[0]
        W = _dense_w(H, sigma, delta_w)
        Kc = W + (J.T @ J) / delta_c
        L = jnp.linalg.cholesky(Kc)
        ok = jnp.all(jnp.isfinite(L)) & (n >= 0)
        # Keep the pytree finite so a failed factor never poisons selects.
        L = jnp.where(ok, L, jnp.eye(n, dtype=Kc.dtype))
        return (L, W, J, jnp.asarray(delta_c, Kc.dtype)), ok

    @part("condensed_solve")
    def _condensed_solve(self, fac, r_x, r_c):
        L, W, J, dc = fac
        rhs = r_x + J.T @ r_c / dc
        dx = jax.scipy.linalg.cho_solve((L, True), rhs)
        dy = (J @ dx - r_c) / dc
        return dx, dy

    @part("kkt_solve")
    def solve(self, fac, r_x, r_c):
        _, W, J, dc = fac
        inner = functools.partial(self._condensed_solve, fac)
        return _refined(inner, self.refinement_steps, W, J, dc, r_x, r_c)


class DenseLUKKTSolver(AbstractKKTSolver):
    """Dense LU (partial pivoting) of the equilibrated unreduced KKT matrix,
    with the condensed Cholesky kept as the inertia test.

    The condensed matrix ``W + J^T J / delta_c`` has a condition number of
    order ``|J|^2 / delta_c``: with ``delta_c`` near ``1e-9`` and Jacobian
    entries of a few hundred, `DenseKKTSolver`'s refinement stalls and the
    step is wrong in many digits (on HS109 the iterates then crawl along
    the constraints). The unreduced LU is backward stable whatever
    ``delta_c``. A numerically singular ``K`` can pass the Cholesky with a
    pivot at round-off level; the equilibrated LU then has one too, and the
    factor counts as wrong inertia (``delta_w`` grows). Cost per
    factorisation ``O((n + m)^3)``.
    """

    refinement_steps: int = eqx.field(default=2, static=True)

    @part("kkt_factor")
    def factor(self, H, J, sigma, delta_w, delta_c):
        n, m = sigma.shape[0], J.shape[0]
        W = _dense_w(H, sigma, delta_w)
        dc = jnp.asarray(delta_c, W.dtype)
        L = jnp.linalg.cholesky(W + (J.T @ J) / dc)
        K = jnp.block([[W, J.T], [J, -dc * jnp.eye(m, dtype=W.dtype)]])
        # symmetric equilibration (each row's largest entry near 1), so that
        # the pivot test does not depend on the scale of W or delta_w
        D = 1.0 / jnp.sqrt(jnp.maximum(jnp.max(jnp.abs(K), axis=1), TINY))
        lu, piv = jax.scipy.linalg.lu_factor(D[:, None] * K * D[None, :])
        u = jnp.abs(jnp.diagonal(lu))
        ok = jnp.all(jnp.isfinite(L)) & jnp.all(jnp.isfinite(lu)) & (jnp.min(u) > EPS * jnp.max(u))
        # a failed factor never poisons selects
        lu = jnp.where(ok, lu, jnp.eye(n + m, dtype=W.dtype))
        return ((lu, piv), D, W, J, dc), ok

    @part("kkt_solve")
    def solve(self, fac, r_x, r_c):
        lu, D, W, J, dc = fac
        n = W.shape[0]

        def unreduced(e_x, e_c):
            d = D * jax.scipy.linalg.lu_solve(lu, D * jnp.concatenate([e_x, e_c]))
            return d[:n], d[n:]

        return _refined(unreduced, self.refinement_steps, W, J, dc, r_x, r_c)


@part("gmres")
def gmres(matvec, precond, b, k, restarts=2, rtol=0.0):
    """Solve A d = b by right-preconditioned GMRES from d = 0: at most
    `restarts` cycles of at most k Arnoldi steps each.

    A cycle stops early once its residual estimate ||b - A d||_2 is at most
    ``rtol * ||b||_2``, and a restart is taken only while the true residual
    is above it; ``rtol = 0`` always takes every step. The small least-squares
    problem is kept in QR form, updated by one Givens rotation per step (the
    orthogonal factor is stored whole, so each update is vectorised), which
    gives the residual estimate for free. Each step's preconditioned vector
    z_j and its product A z_j are kept, so the correction (sum y_j z_j) and
    the true residual after it come without another call: the program holds
    one traced copy each of `matvec` and `precond` (compile time). Fixed
    shapes and `lax.while_loop` keep it jit- and vmap-friendly; it needs no
    transpose of `matvec`, so it can sit inside a `custom_linear_solve`.
    Returns d."""
    dt, n = b.dtype, b.shape[0]
    tol = rtol * jnp.linalg.norm(b)
    below = jnp.arange(k + 1)

    def cycle(d, r):
        beta = jnp.linalg.norm(r)
        V = jnp.zeros((k + 1, n), dt).at[0].set(r / jnp.where(beta > 0, beta, 1.0))
        Z = jnp.zeros((k, n), dt)  # z_j = precond(V[j])
        W = jnp.zeros((k, n), dt)  # A z_j
        R = jnp.zeros((k + 1, k), dt)
        Q = jnp.eye(k + 1, dtype=dt)  # Q^T Hessenberg = R
        g = jnp.zeros(k + 1, dt).at[0].set(beta)  # Q^T beta e1

        def more(c):
            j, g = c[0], c[-1]
            return (j < k) & (jnp.abs(g[j]) > tol)

        def arnoldi(c):
            j, V, Z, W, R, Q, g = c
            z = precond(V[j])
            w = matvec(z)
            Z, W = Z.at[j].set(z), W.at[j].set(w)
            h = jnp.zeros(k + 1, dt)
            for _ in range(2):  # classical Gram-Schmidt, twice (CGS2) for orthogonality
                hj = V @ w * (below <= j)
                w = w - hj @ V
                h = h + hj
            nw = jnp.linalg.norm(w)
            h = h.at[j + 1].set(nw)
            V = V.at[j + 1].set(jnp.where(nw > 0, w / jnp.where(nw > 0, nw, 1.0), 0.0))
            col = Q.T @ h
            a, e = col[j], col[j + 1]
            rho = jnp.hypot(a, e)
            cs = jnp.where(rho > 0, a / jnp.where(rho > 0, rho, 1.0), 1.0)
            sn = jnp.where(rho > 0, e / jnp.where(rho > 0, rho, 1.0), 0.0)
            R = R.at[:, j].set(col.at[j].set(rho).at[j + 1].set(0.0))
            gj, gj1 = g[j], g[j + 1]
            g = g.at[j].set(cs * gj + sn * gj1).at[j + 1].set(cs * gj1 - sn * gj)
            qj, qj1 = Q[:, j], Q[:, j + 1]
            Q = Q.at[:, j].set(cs * qj + sn * qj1).at[:, j + 1].set(cs * qj1 - sn * qj)
            return j + 1, V, Z, W, R, Q, g

        j, _, Z, W, R, _, g = lax.while_loop(
            more, arnoldi, (jnp.asarray(0, jnp.int32), V, Z, W, R, Q, g)
        )
        # the steps not taken become identity rows with a zero right-hand side
        taken = below[:k] < j
        Rk = jnp.where(taken[:, None] & taken[None, :], R[:k], jnp.eye(k, dtype=dt))
        Rk = Rk + jnp.diag(jnp.where(jnp.diagonal(Rk) == 0, 1.0, 0.0))  # breakdown guard
        y = jax.scipy.linalg.solve_triangular(Rk, jnp.where(taken, g[:k], 0.0), lower=False)
        return d + y @ Z, r - y @ W

    def again(c):
        i, _, r = c
        return (i < restarts) & (jnp.linalg.norm(r) > tol)

    def restart(c):
        i, d, r = c
        return (i + 1, *cycle(d, r))

    _, d, _ = lax.while_loop(again, restart, (jnp.asarray(0, jnp.int32), jnp.zeros_like(b), b))
    return d
