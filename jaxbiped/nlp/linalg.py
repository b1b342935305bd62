"""Pluggable linear algebra and derivative evaluation of the NLP solver.

The interior-point loop never touches a matrix itself: it asks a
*derivative evaluator* for the Jacobian ``J`` and the Lagrangian Hessian
``H`` (in whatever format the evaluator likes) and hands them, unchanged, to
a *KKT solver*.  A structured pair (e.g. block-tridiagonal for collocation)
plugs in by implementing both protocols and passing instances via
``SolverOptions(kkt_solver=..., derivatives=...)``.  Both must be hashable
(frozen dataclasses), since they are static arguments of the jit.

KKT solver protocol
-------------------
``factor(H, J, sigma, delta_w, delta_c) -> (fac, inertia_ok)`` factors the
regularised quasi-definite matrix::

    K = [[H + diag(sigma) + delta_w I,  J^T      ],
         [J,                            -delta_c I]]

with ``H (n, n)`` or ``None`` (meaning zero; used by restoration and the
multiplier estimate), ``J (m, n)``, ``sigma (n,)`` >= 0, scalars
``delta_w >= 0`` and ``delta_c > 0``.  ``inertia_ok`` (bool scalar) must be
True iff ``K`` has inertia ``(n, m, 0)``; ``fac`` is any pytree.
``solve(fac, r_x, r_c) -> (dx, dy)`` returns ``K^{-1} [r_x; r_c]``.

Why the inertia test is a Cholesky: for ``delta_c > 0``, ``K`` is congruent
to ``blockdiag(W + J^T J / delta_c, -delta_c I)`` with ``W = H + diag(sigma)
+ delta_w I`` (block elimination of the (2,2) block), so by Sylvester's law
of inertia ``K`` has inertia ``(n, m, 0)`` iff the condensed matrix
``W + J^T J / delta_c`` is positive definite, i.e. iff its Cholesky
factorisation succeeds (JAX returns NaNs on failure, which we test).  This
holds for rank-deficient ``J`` (duplicated constraints) because ``delta_c > 0``
always.  The condensed solve is ill-conditioned when ``delta_c`` is tiny, so
``solve`` applies iterative refinement on the *unreduced* system, which
converges while ``eps * cond(condensed)`` << 1.

Derivative evaluator protocol
-----------------------------
``gradient(f, x) -> (n,)``, ``jacobian(c, x) -> J`` (format consumed by the
KKT solver; dense ``(m, n)`` here), ``hessian(lag, x) -> H`` where ``lag``
is the scalar Lagrangian ``x -> f(x) + y . c(x)``;
``value_and_gradient(f, x) -> (f(x), g)`` and ``value_and_jacobian(c, x)
-> (c(x), J)`` also return the value, which the forward or reverse pass
computes anyway (the interior-point loop takes its start values from them,
so no separate copy of ``f`` and ``c`` is compiled).  The loop forms
``J^T y`` and ``J v`` only through ``jac_t_vec`` / ``jac_vec`` so that
structured formats do not need to densify.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp


@dataclasses.dataclass(frozen=True)
class DenseDerivatives:
    """Dense derivatives by JAX autodiff (``jax.grad/jacfwd/hessian``)."""

    def gradient(self, f, x):
        return jax.grad(f)(x)

    def value_and_gradient(self, f, x):
        return jax.value_and_grad(f)(x)

    def jacobian(self, c, x):
        return jax.jacfwd(c)(x)

    def value_and_jacobian(self, c, x):
        # jacfwd's own pushforward, keeping the primal it computes anyway
        v, J = jax.vmap(lambda t: jax.jvp(c, (x,), (t,)), out_axes=(None, 1))(
            jnp.eye(x.shape[0], dtype=x.dtype))
        return v, J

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


@dataclasses.dataclass(frozen=True)
class DenseKKTSolver:
    """Dense Cholesky of the condensed matrix plus iterative refinement.

    Cost per factorisation ``O(n^3 + m n^2)``; fine up to ~10^3 variables.
    """

    refinement_steps: int = 3

    def factor(self, H, J, sigma, delta_w, delta_c):
        n = sigma.shape[0]
        W = jnp.diag(sigma + delta_w)
        if H is not None:
            W = W + H
        Kc = W + (J.T @ J) / delta_c
        L = jnp.linalg.cholesky(Kc)
        ok = jnp.all(jnp.isfinite(L)) & (n >= 0)
        # Keep the pytree finite so a failed factor never poisons selects.
        L = jnp.where(ok, L, jnp.eye(n, dtype=Kc.dtype))
        return (L, W, J, jnp.asarray(delta_c, Kc.dtype)), ok

    def _condensed_solve(self, fac, r_x, r_c):
        L, W, J, dc = fac
        rhs = r_x + J.T @ r_c / dc
        dx = jax.scipy.linalg.cho_solve((L, True), rhs)
        dy = (J @ dx - r_c) / dc
        return dx, dy

    def solve(self, fac, r_x, r_c):
        _, W, J, dc = fac

        def refine(_, d):
            dx, dy = d
            # Residual of the unreduced quasi-definite system.
            e_x = r_x - (W @ dx + J.T @ dy)
            e_c = r_c - (J @ dx - dc * dy)
            cx, cy = self._condensed_solve(fac, e_x, e_c)
            return dx + cx, dy + cy

        d = self._condensed_solve(fac, r_x, r_c)
        return jax.lax.fori_loop(0, self.refinement_steps, refine, d)

    def factor_and_solve(self, H, J, sigma, delta_w, delta_c, r_x, r_c):
        fac, ok = self.factor(H, J, sigma, delta_w, delta_c)
        return self.solve(fac, r_x, r_c), ok


def gmres_fixed(matvec, precond, r, k):
    """k steps of right-preconditioned GMRES for A d = r from d = 0.

    A fixed k keeps it jit- and vmap-friendly; unlike jax.scipy's gmres it
    needs no transpose of `matvec` (so it can sit inside a
    `custom_linear_solve`). Returns the (k-step) correction d."""
    beta = jnp.linalg.norm(r)
    safe = jnp.where(beta > 0, beta, 1.0)
    V = jnp.zeros((k + 1, r.shape[0]), r.dtype).at[0].set(r / safe)
    Hm = jnp.zeros((k + 1, k), r.dtype)

    def arnoldi(j, c):
        V, Hm = c
        w = matvec(precond(V[j]))
        for _ in range(2):  # classical Gram-Schmidt, twice (CGS2) for orthogonality
            h = V @ w * (jnp.arange(k + 1) <= j)
            w = w - h @ V
            Hm = Hm.at[:, j].add(h)
        nw = jnp.linalg.norm(w)
        Hm = Hm.at[j + 1, j].set(nw)
        V = V.at[j + 1].set(jnp.where(nw > 0, w / jnp.where(nw > 0, nw, 1.0), 0.0))
        return V, Hm

    V, Hm = jax.lax.fori_loop(0, k, arnoldi, (V, Hm))
    e1 = jnp.zeros(k + 1, r.dtype).at[0].set(beta)
    yk = jnp.linalg.lstsq(Hm, e1)[0]
    return precond(yk @ V[:k])


def gmres_restarted(matvec, precond, b, k, restarts=2):
    """Solve A d = b by `restarts` restarts of `gmres_fixed` (k steps each), from
    d = 0; one traced copy of the inner loop (compile time)."""
    return jax.lax.fori_loop(
        0, restarts, lambda _, d: d + gmres_fixed(matvec, precond, b - matvec(d), k),
        jnp.zeros_like(b))
