"""Step-to-step (Poincare) stability of the closed-loop gait.

The section is the instant just after an impact (legs relabelled): the map
P takes the post-impact state x_k (10,) to the next one, x_{k+1} = P(x_k).
The fixed point x* = P(x*) is found by Newton's method (optimistix) with the
Jacobian from forward-mode autodiff through the diffrax solve, the touchdown
event and the impact map; it is differentiable with respect to the
controller and the parameters by the implicit function theorem.

The rate of convergence lambda is the largest modulus among the eigenvalues
of dP/dx at x*. The spectral radius is a max of moduli, so it is
non-differentiable where two eigenvalues of largest modulus cross, and a
complex pair has one modulus: `spectral_radius` returns the modulus of the
largest eigenvalue (the pair shares it), and its gradient is the gradient of
that eigenvalue's modulus, valid while it is simple in modulus.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from .model import BipedParams
from .simulate import SimOptions, simulate_step


class PoincareResult(eqx.Module):
    """Fixed point `fixed_point` (10,), `jacobian` (10, 10), `eigenvalues` (10,)
    complex, `spectral_radius` lambda, `residual` |P(x*) - x*|_inf, `converged`,
    and the `step` simulated from x*."""

    fixed_point: jax.Array
    jacobian: jax.Array
    eigenvalues: jax.Array
    spectral_radius: jax.Array
    residual: jax.Array
    converged: jax.Array
    step: object


def poincare_map(params: BipedParams, controller, x, t_knots, options: SimOptions = SimOptions()):
    """x_{k+1} = P(x_k): the post-impact state after one simulated step."""
    return simulate_step(params, controller, x, t_knots, options=options).x_plus


def spectral_radius(J):
    """Largest eigenvalue modulus of a real square matrix."""
    ev = jnp.linalg.eigvals(J)
    return jnp.max(jnp.abs(ev))


def fixed_point(params: BipedParams, controller, x0, t_knots, *, tol: float = 1e-10,
                max_steps: int = 30, options: SimOptions = SimOptions()) -> PoincareResult:
    """Newton solve of P(x) = x from `x0` (e.g. the nominal gait's first state)."""

    def residual(x, args):
        params, controller = args
        return poincare_map(params, controller, x, t_knots, options) - x

    sol = optx.root_find(residual, optx.Newton(rtol=tol, atol=tol), jnp.asarray(x0, dtype=float),
                         args=(params, controller), max_steps=max_steps, throw=False)
    x_star = sol.value
    J = jax.jacfwd(lambda x: poincare_map(params, controller, x, t_knots, options))(x_star)
    step = simulate_step(params, controller, x_star, t_knots, options=options)
    res = jnp.max(jnp.abs(step.x_plus - x_star))
    ev = jnp.linalg.eigvals(J)
    ok = (sol.result == optx.RESULTS.successful) & (res < 1e3 * tol) & ~step.fell
    return PoincareResult(fixed_point=x_star, jacobian=J, eigenvalues=ev,
                          spectral_radius=jnp.max(jnp.abs(ev)), residual=res, converged=ok,
                          step=step)
