"""Derivatives and optimality measures at the current iterate.

One pass per iteration evaluates ``f``, ``c``, their gradient and Jacobian
(the values come from the derivative passes, so no separate copy of ``f``
and ``c`` is compiled) and, only where a step will be taken, the exact
Hessian of the Lagrangian.  The first pass also sets the scaling and the
slacks (`scaled_start`), from the same derivatives.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .. import _batching
from .._scope import part
from .initialisation import scaled_start
from .termination import OptimalityMeasures, acceptable, converged, optimality_measures


class IterateInfo(eqx.Module):
    """What one iteration derives from the state at its iterate.

    Attributes:
      g: scaled objective gradient, shape ``(N,)``.
      J: scaled constraint Jacobian (the derivative evaluator's format).
      H: Hessian of the scaled Lagrangian (zeros where no step follows).
      JTy: ``J^T y``, shape ``(N,)``.
      finite: ``f``, ``c``, ``g``, ``J`` and ``H`` are all finite.
      measures: `OptimalityMeasures`.
      kkt_error: ``E_0``.
      violation: largest violation of the original constraints and bounds.
      converged: the termination test holds.
      acceptable: the acceptable-level test holds.
      dual_inf: unscaled dual infeasibility ``||grad L||_inf / obj_scale``.
      dist_lower, dist_upper: ``z - zl``, ``zu - z`` (1 where infinite).
    """

    g: jax.Array
    J: object
    H: object
    JTy: jax.Array
    finite: jax.Array
    measures: OptimalityMeasures
    kkt_error: jax.Array
    violation: jax.Array
    converged: jax.Array
    acceptable: jax.Array
    dual_inf: jax.Array
    dist_lower: jax.Array
    dist_upper: jax.Array


@part("iterate")
def evaluate_iterate(problem, start, opt, st):
    """``(state, info)`` at ``st.z``: the state scaled in the first
    iteration (where ``obj_scale = 1`` and ``con_scale = 1`` so far), and
    the `IterateInfo`."""
    D = opt.derivatives
    fx, g = D.value_and_gradient(lambda z: st.obj_scale * problem.objective(z), st.z)
    cx, J = D.value_and_jacobian(lambda z: st.con_scale * problem.constraints(z), st.z)
    first = ~st.scaled
    st = jax.tree_util.tree_map(
        lambda a, b: jnp.where(first, a, b), scaled_start(problem, start, opt, st, fx, cx, g, J), st
    )
    z = st.z
    g = jnp.where(first, st.obj_scale, 1.0) * g
    J = jnp.where(first, st.con_scale, 1.0)[:, None] * J
    df, Dc, y = st.obj_scale, st.con_scale, st.y
    dL, dU = problem.distances(z)
    JTy = D.jac_t_vec(J, y)
    measures = optimality_measures(problem, opt, st, g, JTy, dL, dU)
    viol = problem.violation(z, st.c, Dc)
    conv = converged(measures, viol, df, opt)

    # The Hessian only feeds the next step: none is taken from a converged
    # iterate, so the last iteration of every solve skips it (one of the
    # 4-7 Hessians of a warm re-solve), nor by a multiplier estimate.
    # (`any_cond`: under vmap, the batch skips it only if no member needs it.)
    def hessian():
        return D.hessian(
            lambda q: df * problem.objective(q) + jnp.dot(y, Dc * problem.constraints(q)), z
        )

    def no_hessian():
        # zeros of the Hessian's type, which depends on the evaluator and
        # z only: traced from a linear Lagrangian, not from a second trace
        # of the model's second derivatives (about 1 s of tracing)
        return jax.tree_util.tree_map(
            lambda a: jnp.zeros(a.shape, a.dtype),
            jax.eval_shape(lambda: D.hessian(lambda q: jnp.sum(0.0 * q), z)),
        )

    H = _batching.any_cond(~(conv | st.estimate_y), hessian, no_hessian)
    finite = (
        jnp.isfinite(st.f)
        & jnp.all(jnp.isfinite(st.c))
        & jnp.all(jnp.isfinite(g))
        & jnp.all(
            jnp.array(
                [jnp.all(jnp.isfinite(a)) for a in jax.tree_util.tree_leaves((J, H))] + [True]
            )
        )
    )
    info = IterateInfo(
        g=g,
        J=J,
        H=H,
        JTy=JTy,
        finite=finite,
        measures=measures,
        kkt_error=measures.error(0.0),
        violation=viol,
        converged=conv,
        acceptable=acceptable(measures, viol, df, opt),
        dual_inf=measures.dual / df,
        dist_lower=dL,
        dist_upper=dU,
    )
    return st, info
