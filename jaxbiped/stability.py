"""Step-to-step (Poincare) stability of the closed-loop gait.

The section is the instant just after an impact (legs relabelled): the map
P takes the post-impact state x_k (10,) to the next one, x_{k+1} = P(x_k).
The fixed point x* = P(x*) is found by Newton's method
(`poincare.newton_fixed_point`) with the Jacobian from forward-mode autodiff
through the diffrax solve, the touchdown event and the impact map; it is differentiable with respect to the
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

from .model import BipedParams
from .poincare import newton_fixed_point
from .poincare import spectral_radius as _eigen_radius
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
    return _eigen_radius(J)[1]


def fixed_point(
    params: BipedParams,
    controller,
    x0,
    t_knots,
    *,
    warmup_steps: int = 0,
    tol: float = 1e-10,
    max_steps: int = 30,
    options: SimOptions = SimOptions(),
) -> PoincareResult:
    """Newton solve of P(x) = x from `x0` (e.g. the nominal gait's first state).

    A periodic gait can have several closed-loop orbits (an unstable one near
    the nominal touchdown and a stable one with late touchdown, docs/formulation.md
    section 3). Newton finds the one nearest to its start; `warmup_steps` > 0
    first walks that many steps from `x0`, which lands near a stable orbit if
    one attracts x0; if that walk falls, Newton starts from `x0` itself.
    """
    if warmup_steps > 0:
        from .simulate import walk

        w = walk(params, controller, x0, t_knots, warmup_steps, options=options)
        x0 = jnp.where(jnp.any(w.fell), jnp.asarray(x0, dtype=float), w.x_plus[-1])

    def step_map(x, args):
        params, controller = args
        step = simulate_step(params, controller, x, t_knots, options=options)
        return (step.x_plus,), step

    newton = newton_fixed_point(
        step_map, jnp.asarray(x0, dtype=float), (params, controller), tol=tol, max_steps=max_steps
    )
    x_star, step, (J,) = newton.x, newton.aux, newton.jacobian
    successful = newton.converged
    res = jnp.max(jnp.abs(step.x_plus - x_star))
    ev, radius = _eigen_radius(J)
    ok = successful & (res < 1e3 * tol) & ~step.fell
    return PoincareResult(
        fixed_point=x_star,
        jacobian=J,
        eigenvalues=ev,
        spectral_radius=radius,
        residual=res,
        converged=ok,
        step=step,
    )


def _flow_to(params: BipedParams, controller, x0, t_knots, t_end, options: SimOptions):
    """State (10,) at time t_end <= T of single support from x0, no touchdown event."""
    from .simulate import solve_segment

    n = t_knots.shape[0] - 1
    y0 = jnp.concatenate([jnp.asarray(x0, dtype=float), jnp.zeros(1)])

    def interval(y, k):
        t0, t1 = t_knots[k], jnp.minimum(t_knots[k + 1], t_end)

        def run(y):
            sol, _, _ = solve_segment(controller, params, y, t0, t1, k, jnp.array(False), options)
            return sol.ys[0][-1]

        return jax.lax.cond(t0 < t_end, run, lambda y: y, y), None

    y, _ = jax.lax.scan(interval, y0, jnp.arange(n))
    return y[:10]


def saltation_jacobian(
    params: BipedParams, controller, x, t_knots, options: SimOptions = SimOptions()
):
    """dP/dx assembled from its pieces, to cross-check the autodiff Jacobian.

    With t* the touchdown time, Phi = d x(t*) / d x0 at fixed time, g(x) the
    swing-foot height and f- the closed-loop vector field just before impact,
    the map's Jacobian is (saltation matrix of a state-triggered jump)

        dP/dx = dDelta(x-) (I - f- grad g^T / (grad g . f-)) Phi.

    Valid when touchdown happens before T (the step's last interval).
    """
    from . import model
    from .simulate import vector_field

    step = simulate_step(params, controller, x, t_knots, options=options)
    t_star = step.duration
    Phi = jax.jacfwd(lambda x0: _flow_to(params, controller, x0, t_knots, t_star, options))(x)
    x_minus = step.x_minus
    n = t_knots.shape[0] - 1
    k = jnp.clip(jnp.searchsorted(t_knots, t_star, side="left") - 1, 0, n - 1)
    f_minus = vector_field(
        t_star, jnp.concatenate([x_minus, jnp.zeros(1)]), (controller, params, k)
    )[:10]
    grad_g = jnp.concatenate([model.swing_foot_jacobian(x_minus[:5], params)[1], jnp.zeros(5)])
    S = jnp.eye(10) - jnp.outer(f_minus, grad_g) / (grad_g @ f_minus)
    dDelta = jax.jacfwd(lambda xm: jnp.concatenate(model.impact_map(xm[:5], xm[5:], params)))(
        x_minus
    )
    return dDelta @ S @ Phi
