"""The paper's time-varying LQR baseline.

At every knot k the single-support dynamics x' = f(x, u) are linearised about
the nominal (x_k, u_k): A_k = df/dx (10, 10), B_k = df/du (10, 4); the gain
K_k = R^-1 B_k^T P_k comes from the continuous algebraic Riccati equation of
(A_k, B_k, Q, R) (frozen-time LQR). Between knots K(t) is interpolated
linearly; the control is U = U_ff - K(t) (x - x_nom(t)).

The Riccati equation is solved by the matrix sign function of the Hamiltonian
(Newton iteration with determinant scaling; Roberts 1971, Byers 1987), which
needs only dense inverses and so runs inside jit and vmap.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .. import model
from .reference import Reference


def care(A, B, Q, R, iterations: int = 60):
    """Stabilising solution P of A^T P + P A - P B R^-1 B^T P + Q = 0 (sign-function method)."""
    n = A.shape[0]
    G = B @ jnp.linalg.solve(R, B.T)
    H = jnp.block([[A, -G], [-Q, -A.T]])

    def body(_, Z):
        Zi = jnp.linalg.inv(Z)
        # determinant scaling speeds up the first iterations
        c = jnp.abs(jnp.linalg.det(Z)) ** (-1.0 / (2 * n))
        c = jnp.where(jnp.isfinite(c) & (c > 0), c, 1.0)
        return 0.5 * (c * Z + Zi / c)

    W = jax.lax.fori_loop(0, iterations, body, H)
    W11, W12, W21, W22 = W[:n, :n], W[:n, n:], W[n:, :n], W[n:, n:]
    lhs = jnp.concatenate([W12, W22 + jnp.eye(n)], axis=0)
    rhs = -jnp.concatenate([W11 + jnp.eye(n), W21], axis=0)
    P = jnp.linalg.lstsq(lhs, rhs)[0]
    return 0.5 * (P + P.T)


def knot_gains(reference: Reference, params, Q, R):
    """Frozen-time LQR gains K_k (N+1, 4, 10) at the knots (knot N uses u_{N-1})."""
    u = jnp.concatenate([reference.u, reference.u[-1:]], axis=0)
    x = jnp.concatenate([reference.q, reference.dq], axis=1)

    def gain(xk, uk):
        A = jax.jacfwd(lambda xx: model.state_derivative(xx, uk, params))(xk)
        B = jax.jacfwd(lambda uu: model.state_derivative(xk, uu, params))(uk)
        P = care(A, B, Q, R)
        return jnp.linalg.solve(R, B.T @ P)

    return jax.vmap(gain)(x, u)


class TVLQR(eqx.Module):
    """Time-varying LQR about a `Reference`: U = U_ff - K(t) (x - x_nom(t))."""

    reference: Reference
    gains: jax.Array  # (N+1, 4, 10)

    @classmethod
    def build(cls, reference: Reference, params, q_weight=100.0, dq_weight=1.0, r_weight=0.01):
        """Gains for Q = diag(q_weight (x5), dq_weight (x5)), R = r_weight I."""
        Q = jnp.diag(jnp.concatenate([jnp.full(5, q_weight), jnp.full(5, dq_weight)]))
        R = r_weight * jnp.eye(4)
        return cls(reference=reference, gains=knot_gains(reference, params, Q, R))

    def __call__(self, t, k, q, dq, params):
        ref = self.reference
        n = ref.knots
        q_des, dq_des = ref.state(t, k)
        kk = jnp.clip(k, 0, n - 1)
        s = jnp.clip((t - ref.t[kk]) / (ref.t[kk + 1] - ref.t[kk]), 0.0, 1.0)
        s = jnp.where(k >= n, 1.0, s)
        K = (1 - s) * self.gains[kk] + s * self.gains[kk + 1]
        err = jnp.concatenate([q - q_des, dq - dq_des])
        return ref.torque(k) - K @ err
