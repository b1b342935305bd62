"""Start point, scaling, warm start and the multiplier estimate.

* The start point is pushed into the interior of the bounds by
  ``bound_push`` (relative, and at most that fraction of a two-sided
  interval), as IPOPT's ``bound_push`` / ``bound_frac`` do with one
  constant; the slacks start at the pushed ``ineq(x0)``.
* Gradient-based scaling (IPOPT ``nlp_scaling_method=gradient-based``): the
  objective by ``min(1, 100 / max|grad f|)``, each constraint row by
  ``min(1, 100 / max_j |J_ij|)``.  As in IPOPT the objective's factor comes
  from the gradient at ``x0`` as given (before the push).  The factors come
  from the first iteration's derivatives (`scaled_start`), so no
  separate copy of the Jacobian is compiled for them.
* Cold start: bound multipliers 1, ``y`` a least-squares estimate.  Warm
  start (``init_multipliers``): the given multipliers, scaled, bound and
  inequality multipliers raised to ``warm_start_mult_floor * mu_init``;
  ``y`` is estimated as for a cold start if the given ``eq`` multipliers
  are all zero.
* The least-squares estimate of ``y`` is, as in IPOPT, discarded (``y =
  0``) when ``max |y| > 1e3`` (``constr_mult_init_max``) or not finite.
  Departure: it is an iteration of its own (``estimate_y``), made with the
  Newton step's factorisation and solve (`direction`), since a
  separate copy would compile the Jacobian, the factorisation and the
  solve once more; it is also made on leaving restoration.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax

from .. import _results as R
from .._results import Status
from .._scope import part
from .filter import Filter
from .problem import DTYPE, amax
from .state import IterateState


class Start(eqx.Module):
    """What the first iteration needs besides the state.

    Attributes:
      push_lower, push_upper: distance by which a point is pushed off each
        finite bound, shape ``(N,)``.
      moved: the push moved ``x0``.
      given_obj_scale: objective factor from the gradient at ``x0`` as
        given (``nan`` where it was not evaluated).
      given_con_scale: constraint row factors from the Jacobian at ``x0``
        as given, shape ``(m,)`` (``nan`` where it was not evaluated).
      mu0: initial barrier parameter.
      warm: multipliers were given (static).
    """

    push_lower: jax.Array
    push_upper: jax.Array
    moved: jax.Array
    given_obj_scale: jax.Array
    given_con_scale: jax.Array
    mu0: jax.Array
    warm: bool = eqx.field(static=True)


def push_inside(problem, push_lower, push_upper, z):
    """``z`` moved at least ``push_lower`` / ``push_upper`` off its finite
    bounds."""
    z = jnp.where(problem.has_lower, jnp.maximum(z, problem.zl + push_lower), z)
    return jnp.where(problem.has_upper, jnp.minimum(z, problem.zu - push_upper), z)


def objective_scale(g_raw):
    """IPOPT's gradient-based factor ``min(1, 100 / max |g|)``."""
    return jnp.minimum(1.0, 100.0 / jnp.maximum(amax(g_raw), 1e-300))


def constraint_scale(opt, J_raw):
    """IPOPT's gradient-based row factors ``min(1, 100 / max_j |J_ij|)``."""
    return jnp.minimum(1.0, 100.0 / jnp.maximum(opt.derivatives.jac_row_max_abs(J_raw), 1e-300))


def scaling_factors(start, opt, g_raw, J_raw):
    """``(obj_scale, con_scale)``: from the derivatives at ``x0`` as given
    where the push moved it (as IPOPT scales: before its push), else from
    the first iteration's unscaled gradient and Jacobian; 1 where scaling is
    off or a factor is not finite."""
    df = jnp.where(
        start.moved & jnp.isfinite(start.given_obj_scale),
        start.given_obj_scale,
        objective_scale(g_raw),
    )
    df = jnp.where(jnp.isfinite(df) & opt.obj_scaling, df, 1.0)
    Dc = jnp.where(
        start.moved & jnp.isfinite(start.given_con_scale),
        start.given_con_scale,
        constraint_scale(opt, J_raw),
    )
    Dc = jnp.where(jnp.isfinite(Dc) & opt.obj_scaling, Dc, 1.0)
    return df, Dc


def initial_state(problem, opt, x0, init, mu_init, bound_push):
    """``(start, state)`` before the first iteration.  ``init``: ``None`` or
    the warm start's `Multipliers` (unscaled; the first
    iteration scales them); ``mu_init`` / ``bound_push``: traced overrides
    of the options (``None``: the options' values)."""
    n, mi, m = problem.n, problem.m_in, problem.m
    xl, xu, hasL, hasU = problem.zl, problem.zu, problem.has_lower, problem.has_upper
    warm = init is not None
    if bound_push is None:
        bound_push = opt.warm_start_bound_push if warm else opt.bound_push
    push = jnp.asarray(bound_push, DTYPE)
    pL = push * jnp.maximum(1.0, jnp.abs(xl))
    pU = push * jnp.maximum(1.0, jnp.abs(xu))
    two = hasL & hasU
    pL = jnp.where(two, jnp.minimum(pL, push * (xu - xl)), pL)
    pU = jnp.where(two, jnp.minimum(pU, push * (xu - xl)), pU)

    # The slacks start at the pushed ineq(x0); the first iteration sets
    # them, from the value its Jacobian pass computes (zero placeholders
    # until then, so that value is ineq(x0) exactly).
    z0 = jnp.concatenate(
        [
            push_inside(problem, pL, pU, jnp.concatenate([x0, jnp.zeros(mi, DTYPE)]))[:n],
            jnp.zeros(mi, DTYPE),
        ]
    )
    # Where the push moved x0, the gradient and Jacobian at x0 as given are
    # one more evaluation, made here once; elsewhere the first iteration's
    # are used. (The slacks' -1 entries in the inequality rows never set a
    # factor below 1.)
    moved = jnp.any(z0[:n] != x0)
    given = jnp.concatenate([x0, jnp.zeros(mi, DTYPE)])
    df_given, Dc_given = lax.cond(
        moved & opt.obj_scaling,
        lambda: (
            objective_scale(opt.derivatives.gradient(problem.objective, given)),
            constraint_scale(opt, opt.derivatives.jacobian(problem.constraints, given)),
        ),
        lambda: (jnp.asarray(jnp.nan, DTYPE), jnp.full(m, jnp.nan, DTYPE)),
    )
    mu0 = jnp.asarray(opt.mu_init if mu_init is None else mu_init, DTYPE)
    start = Start(
        push_lower=pL,
        push_upper=pU,
        moved=moved,
        given_obj_scale=df_given,
        given_con_scale=Dc_given,
        mu0=mu0,
        warm=warm,
    )

    if warm:
        zl0 = jnp.concatenate([init.lower, init.ineq]).astype(DTYPE)
        zu0 = jnp.concatenate([init.upper, jnp.zeros(mi, DTYPE)]).astype(DTYPE)
        y0 = jnp.concatenate([init.eq, -init.ineq]).astype(DTYPE)
        # all-zero equality multipliers carry no information
        estimate_y0 = jnp.all(init.eq == 0)
    else:
        zl0 = jnp.where(hasL, 1.0, 0.0).astype(DTYPE)
        zu0 = jnp.where(hasU, 1.0, 0.0).astype(DTYPE)
        y0 = jnp.zeros(m, DTYPE)
        estimate_y0 = jnp.asarray(True)

    i32 = jnp.int32
    state = IterateState(
        z=z0,
        y=y0,
        z_lower=zl0,
        z_upper=zu0,
        f=jnp.asarray(0.0, DTYPE),
        c=jnp.zeros(m, DTYPE),
        mu=mu0,
        obj_scale=jnp.asarray(1.0, DTYPE),
        con_scale=jnp.ones(m, DTYPE),
        theta_max=jnp.asarray(jnp.inf, DTYPE),
        theta_min=jnp.asarray(0.0, DTYPE),
        scaled=jnp.asarray(False),
        filter=Filter.empty(opt.max_filter),
        delta_w_last=jnp.asarray(0.0, DTYPE),
        iteration=jnp.asarray(0, i32),
        status=jnp.asarray(Status.RUNNING, i32),
        in_restoration=jnp.asarray(False),
        restoration_theta0=jnp.asarray(0.0, DTYPE),
        mu_restoration=mu0,
        stall_count=jnp.asarray(0, i32),
        restoration_iter=jnp.asarray(0, i32),
        estimate_y=estimate_y0,
        alpha_primal=jnp.asarray(0.0, DTYPE),
        alpha_dual=jnp.asarray(0.0, DTYPE),
        step_norm=jnp.asarray(0.0, DTYPE),
        delta_w_used=jnp.asarray(0.0, DTYPE),
        acceptable_count=jnp.asarray(0, i32),
        kkt_error=jnp.asarray(jnp.inf, DTYPE),
        dual_inf=jnp.asarray(jnp.inf, DTYPE),
        history=R.IterationHistory.empty(opt.history) if opt.history else None,
    )
    return start, state


@part("scaling")
def scaled_start(problem, start, opt, st, f_raw0, c_raw0, g_raw, J_raw):
    """The state of the first iteration: slacks at the pushed ``ineq(x0)``,
    ``f`` and ``c`` at the start point, the scaling applied (to a warm
    start's multipliers too) and the filter's ``theta`` bounds.
    ``c_raw0`` is ``c`` at the placeholder slacks (zero), so its inequality
    part is ``ineq(x0)``."""
    n, me = problem.n, problem.m_eq
    hasL, hasU = problem.has_lower, problem.has_upper
    df, Dc = scaling_factors(start, opt, g_raw, J_raw)
    z = push_inside(
        problem, start.push_lower, start.push_upper, jnp.concatenate([st.z[:n], c_raw0[me:]])
    )
    c = Dc * jnp.concatenate([c_raw0[:me], c_raw0[me:] - z[n:]])
    th0 = jnp.sum(jnp.abs(c))
    zl, zu, y = st.z_lower, st.z_upper, st.y
    if start.warm:
        floor = opt.warm_start_mult_floor * start.mu0
        zl = jnp.where(hasL, jnp.maximum(zl * df, floor), 0.0)
        zu = jnp.where(hasU, jnp.maximum(zu * df, floor), 0.0)
        y = y * df / Dc
    return dataclasses.replace(
        st,
        z=z,
        f=df * f_raw0,
        c=c,
        z_lower=zl,
        z_upper=zu,
        y=y,
        obj_scale=df,
        con_scale=Dc,
        scaled=jnp.asarray(True),
        theta_max=1e4 * jnp.maximum(1.0, th0),
        theta_min=1e-4 * jnp.maximum(1.0, th0),
    )


@part("multiplier_estimate")
def estimated_multipliers(st, dy):
    """The state after a multiplier estimate: ``y`` from the least-squares
    solve ``dy`` (zero if it is implausible); no step, no iteration
    counted."""
    bad = (amax(dy) > 1e3) | ~jnp.all(jnp.isfinite(dy))
    return dataclasses.replace(st, y=jnp.where(bad, 0.0, dy), estimate_y=jnp.asarray(False))
