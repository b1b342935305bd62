"""Closed-loop metrics at the Poincare fixed point, differentiable in params and gains.

`closed_loop_metrics(params, controller, x_guess, t_knots)` returns lambda
(the largest modulus among the eigenvalues of the Poincare Jacobian dP/dx at
the fixed point x* = P(x*)) and the simulated COT of the step from x*. Both
are differentiable (`jax.jvp`, `jax.jacfwd`; forward mode, as the diffrax
solve) with respect to every array leaf of `params` and `controller` (the
gain wn, the reference's q, dq, u).

**How the derivatives are formed.** Nothing is differentiated through an
iteration. The fixed point is solved with its inputs stop-gradiented, and
the returned values are *first-order-exact surrogates*: functions of theta
(the leaves) whose value and first derivative at theta are those of the
metric, second derivatives not:

- fixed point, implicit function theorem on x* = P(x*, theta):
  ``x(theta) = x* + (I - J)^-1 (P(x*, theta) - x*)`` with the value of the
  correction dropped (so a residual ~tol never moves the values), so
  dx*/dtheta = (I - J)^-1 dP/dtheta (J = dP/dx at x*, held constant);
- COT: ``cot(x*, theta) + cot_x . (x(theta) - x*)`` (total derivative);
- lambda: with u, v the right and left eigenvectors of J for the dominant
  eigenvalue lambda_1 (J u = lambda_1 u, v^T J = lambda_1 v^T, both held
  constant), ``lambda_1(theta) = v^T J(x(theta), theta) u / (v^T u)``
  (the first-order perturbation of a simple eigenvalue), and the metric is
  its modulus, d|l| = Re(conj(l) dl) / |l|.

**Spectral radius choices.** A complex-conjugate pair shares one modulus: the
member with Im >= 0 is used, and both give the same d|l|. The formula is the
derivative of a *simple* dominant eigenvalue: it is invalid where the
dominant modulus is shared by two eigenvalues that are not a conjugate pair
(a crossing: the spectral radius has a kink there) or the dominant
eigenvalue is defective. `gap` (relative distance in modulus to the next
eigenvalue, the conjugate partner excluded) says how far a point is from
such a crossing; trust the gradient where `gap` is not small. The many
eigenvalues near zero at high wn (only the torso zero dynamics survive a
step) are far below the dominant one and do not matter.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from ..poincare import dominant_eigen, newton_fixed_point
from ..simulate import SimOptions, simulate_step, walk

__all__ = ["ClosedLoopMetrics", "closed_loop_metrics", "dominant_eigen"]

_sg = jax.lax.stop_gradient


class ClosedLoopMetrics(eqx.Module):
    """Metrics at the Poincare fixed point.

    Attributes:
        lam: spectral radius of dP/dx (differentiable).
        cot: simulated COT of one step from x* (differentiable).
        fixed_point: x* (10,) (differentiable, by the IFT).
        eigenvalues: (10,) complex, by decreasing modulus.
        gap: relative modulus gap of the dominant eigenvalue (pair).
        residual: |P(x*) - x*|_inf.
        step_duration: s.
        step_length: m.
        converged: Newton converged, residual small, no fall, and a forward
            step (Newton can also land on orbits that walk backwards).
    """

    lam: jax.Array
    cot: jax.Array
    fixed_point: jax.Array
    eigenvalues: jax.Array
    gap: jax.Array
    residual: jax.Array
    step_duration: jax.Array
    step_length: jax.Array
    converged: jax.Array


def _stop(tree):
    return jax.tree_util.tree_map(lambda a: _sg(a) if eqx.is_inexact_array(a) else a, tree)


def closed_loop_metrics(
    params,
    controller,
    x_guess,
    t_knots,
    *,
    warmup_steps: int = 0,
    tol: float = 1e-10,
    max_steps: int = 30,
    options: SimOptions = SimOptions(),
) -> ClosedLoopMetrics:
    """lambda and the simulated COT at the fixed point of the closed-loop step map.

    Args:
        params: the biped (`BipedParams`).
        controller: the feedback law (e.g. `PFL`).
        x_guess: (10,) start of the Newton solve (e.g. the nominal post-impact state).
        t_knots: (N+1,) s, the reference's knot times.
        warmup_steps: > 0 first walks that many steps from `x_guess` (lands
            near an attracting orbit if there is one).
        tol, max_steps: Newton's tolerance and step limit.
        options: simulator options (`SimOptions`).

    Returns:
        `ClosedLoopMetrics`; `lam`, `cot` and `fixed_point` carry first
        derivatives in `params` and `controller` (module docstring).
    """
    t_knots = jnp.asarray(t_knots, float)
    p0, c0 = _stop(params), _stop(controller)
    x0 = _sg(jnp.asarray(x_guess, float))

    def step_at(p, c, x):
        s = simulate_step(p, c, x, t_knots, options=options)
        return s.x_plus, s.cot

    if warmup_steps > 0:
        x0 = walk(p0, c0, x0, t_knots, warmup_steps, options=options).x_plus[-1]
    # J = dP/dx and cot_x at x* come with the solve: constants of the surrogates
    newton = newton_fixed_point(
        lambda x, _: (step_at(p0, c0, x), None), x0, tol=tol, max_steps=max_steps
    )
    xs, successful = _sg(newton.x), newton.converged
    J, cot_x = (_sg(j) for j in newton.jacobian)
    lam1, u, v, gap, eigenvalues = dominant_eigen(J)

    step = simulate_step(params, controller, xs, t_knots, options=options)
    dx = jnp.linalg.solve(jnp.eye(10) - J, step.x_plus - xs)  # IFT
    dx = dx - _sg(dx)  # value 0 (a small residual must not move the values), tangent dx*/dtheta
    x = xs + dx
    cot = step.cot + jnp.dot(cot_x, dx)

    def jac_times(t):
        return jax.jvp(lambda y: step_at(params, controller, y)[0], (x,), (t,))[1]

    Ju = jax.vmap(jac_times)(jnp.stack([jnp.real(u), jnp.imag(u)]))
    Ju = Ju[0] + 1j * Ju[1]
    lam = jnp.abs(jnp.dot(v, Ju) / jnp.dot(v, u))

    residual = jnp.max(jnp.abs(_sg(step.x_plus) - xs))
    ok = successful & (residual < 1e3 * tol) & ~step.fell & (step.step_length > 0)
    return ClosedLoopMetrics(
        lam=lam,
        cot=cot,
        fixed_point=x,
        eigenvalues=eigenvalues,
        gap=gap,
        residual=residual,
        step_duration=_sg(step.duration),
        step_length=_sg(step.step_length),
        converged=ok,
    )
