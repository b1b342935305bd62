"""Poincare-map machinery shared by `jaxbiped.stability` and `jaxbiped.codesign.closed_loop`.

A step map P takes the post-impact state x_k (10,) to the next one. Its fixed
point x* = P(x*) is a periodic gait; the eigenvalues of the Jacobian dP/dx at
x* say whether (and how fast) the gait attracts nearby states. Here: the
Newton solve of the fixed point, the Jacobian by forward-mode autodiff (the
simulator's adjoint), and the eigenvalue summaries.

`newton_fixed_point` linearises the step map once per iterate and returns the
linearisation at the last one: the Jacobian at x* comes with the solve, and
the compiled program holds one forward-mode copy of the simulated step instead
of one for Newton, one for the Jacobian and a plain one for the step itself
(optimistix's Newton keeps its linearisations to itself, so it would need the
other two). That halves the compile time of a fixed point, and its run time.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

__all__ = [
    "NewtonFixedPoint",
    "dominant_eigen",
    "newton_fixed_point",
    "spectral_radius",
]


class NewtonFixedPoint(eqx.Module):
    """The result of `newton_fixed_point`.

    Attributes:
        x: (n,) the last iterate.
        outputs: the step map's outputs at `x` (the first is P(x)).
        jacobian: their Jacobians with respect to x, the same structure (each
            output's shape followed by (n,)).
        aux: the step map's auxiliary (undifferentiated) output at `x`.
        converged: the residual or the last step met the tolerance, with
            everything finite (`newton_fixed_point`).
        steps: the number of linearisations made.
    """

    x: jax.Array
    outputs: object
    jacobian: object
    aux: object
    converged: jax.Array
    steps: jax.Array


def newton_fixed_point(step_map, x0, args=None, *, tol: float, max_steps: int):
    """Newton's method on P(x) = x, with P and its Jacobian at the solution.

    `step_map(x, args)` returns `(outputs, aux)`: `outputs` a tuple of arrays
    whose first is P(x) (n,), all differentiated by forward mode; `aux`
    anything else. Converged: max|P(x) - x| <= tol at an iterate (so a start at
    the fixed point costs one linearisation), or the previous step dx had
    max|dx| <= tol (1 + max|x|) (a residual that round-off keeps above tol).
    It fails on a non-finite value or step, or after `max_steps` steps. The
    result's outputs, Jacobian and aux are those at its `x`. Pure JAX
    (`lax.while_loop`; under `vmap` a finished lane holds its values).
    """
    x0 = jnp.asarray(x0, dtype=float)

    def evaluate(x):
        def f(y):
            outputs, aux = step_map(y, args)
            return outputs, (outputs, aux)

        jac, (outputs, aux) = jax.jacfwd(f, has_aux=True)(x)
        return outputs, jac, aux

    shapes = jax.eval_shape(evaluate, x0)
    empty = jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), shapes)
    false = jnp.array(False)

    def cond(carry):
        _, _, k, _, done, bad = carry
        return ~done & ~bad & (k <= max_steps)

    def body(carry):
        x, _, k, last_small, _, _ = carry
        outputs, jac, aux = evaluate(x)
        r = outputs[0] - x
        dx = jnp.linalg.solve(jnp.eye(x.shape[0]) - jac[0], r)
        finite = (
            jnp.all(jnp.isfinite(r)) & jnp.all(jnp.isfinite(jac[0])) & jnp.all(jnp.isfinite(dx))
        )
        done = finite & ((jnp.max(jnp.abs(r)) <= tol) | last_small)
        small = jnp.max(jnp.abs(dx)) <= tol * (1.0 + jnp.max(jnp.abs(x)))
        # no step after the last linearisation: x stays where outputs were taken
        x_next = jnp.where(done | ~finite | (k >= max_steps), x, x + dx)
        return x_next, (outputs, jac, aux), k + 1, finite & small, done, ~finite

    x, (outputs, jac, aux), k, _, done, _ = jax.lax.while_loop(
        cond, body, (x0, empty, jnp.array(0), false, false, false)
    )
    return NewtonFixedPoint(x=x, outputs=outputs, jacobian=jac, aux=aux, converged=done, steps=k)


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
