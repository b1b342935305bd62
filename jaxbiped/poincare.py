"""Poincare-map machinery shared by `jaxbiped.stability` and `jaxbiped.codesign.closed_loop`.

A step map P takes the post-impact state x_k (10,) to the next one. Its fixed
point x* = P(x*) is a periodic gait; the eigenvalues of the Jacobian dP/dx at
x* say whether (and how fast) the gait attracts nearby states. Here: the
Newton solve of the fixed point, the Jacobian by forward-mode autodiff (the
simulator's adjoint), and the eigenvalue summaries.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import optimistix as optx

__all__ = ["dominant_eigen", "fixed_point_newton", "map_jacobian", "spectral_radius"]


def fixed_point_newton(step_map, x0, args=None, *, tol: float, max_steps: int):
    """Newton's method (optimistix) on `step_map(x, args) - x = 0` from `x0`.

    Non-finite entries of the residual (a failed simulation) are replaced by
    1e3, so that they never reach the linear solver (which raises on them)
    and Newton reports a failure instead. Returns `(x, successful)`:
    the last iterate and whether optimistix reports success (check the
    residual too).
    """

    def residual(x, args):
        r = step_map(x, args) - x
        return jnp.where(jnp.isfinite(r), r, 1e3)

    sol = optx.root_find(
        residual, optx.Newton(rtol=tol, atol=tol), x0, args=args, max_steps=max_steps, throw=False
    )
    return sol.value, sol.result == optx.RESULTS.successful


def map_jacobian(step_map, x):
    """Jacobian of `step_map` at `x` by forward mode (a pytree of outputs gives a pytree)."""
    return jax.jacfwd(step_map)(x)


def spectral_radius(J):
    """`(eigenvalues, radius)` of a real square matrix: its eigenvalues (unsorted,
    complex) and their largest modulus."""
    ev = jnp.linalg.eigvals(J)
    return ev, jnp.max(jnp.abs(ev))


def dominant_eigen(J):
    """Dominant eigenvalue of a real (n, n) matrix with its right/left eigenvectors.

    Returns:
        `(lam1, u, v, gap, eigenvalues)`: lam1 complex (the member
        with Im >= 0 of a conjugate pair), J u = lam1 u, v^T J = lam1 v^T,
        `gap` = (|lam1| - |next|) / |lam1| with the conjugate partner excluded,
        `eigenvalues` sorted by decreasing modulus.
    """
    w, vr = jnp.linalg.eig(J)
    order = jnp.argsort(-jnp.abs(w))
    w, vr = w[order], vr[:, order]
    # of the leading pair (if any) take the member with Im >= 0
    i = jnp.where(
        (jnp.imag(w[0]) < 0) & (jnp.abs(w[1] - jnp.conj(w[0])) < 1e-12 * jnp.abs(w[0])), 1, 0
    )
    lam1, u = w[i], vr[:, i]
    wl, vl = jnp.linalg.eig(J.T)
    v = vl[:, jnp.argmin(jnp.abs(wl - lam1))]
    mod = jnp.abs(w)
    is_pair = jnp.abs(jnp.imag(lam1)) > 1e-10 * jnp.abs(lam1)
    nxt = jnp.where(is_pair, mod[2] if w.shape[0] > 2 else 0.0, mod[1])
    gap = (mod[0] - nxt) / mod[0]
    return lam1, u, v, gap, w
