"""One iteration's step: direction, line search, and the new iterate.

Normal mode: the filter line search; on success the primal-dual update of
Waechter & Biegler 2006 (section 2): the bound multipliers' step from the
primal one, their own fraction-to-the-boundary step, and the safeguard
``z_i in [mu / (kappa_sigma d_i), kappa_sigma mu / d_i]``; the filter is
augmented unless the step was f-type.  On failure, restoration
(`restoration`).  Restoration and multiplier-estimate iterations take
their own updates.  All modes share one line search (`line_search`).
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
from jax import lax

from .._results import Status
from .._scope import part
from .direction import newton_system
from .filter import augmented
from .initialisation import estimated_multipliers
from .line_search import fraction_to_boundary_dual, line_search, step_context
from .problem import amax
from .restoration import enter_restoration, restoration_update


@part("accept_step")
def normal_update(problem, opt, st, info, ls, ctx, mu, system):
    """The state after a normal iteration's line search ``ls``: the accepted
    trial (full, corrected or backtracked) with the multipliers' update, or
    entry into restoration; ``linear_solver_failed`` if the inertia
    correction failed."""
    hasL, hasU = problem.has_lower, problem.has_upper
    y, zl, zu = st.y, st.z_lower, st.z_upper
    dL, dU = info.dist_lower, info.dist_upper
    tau, theta, phi = ctx.tau, ctx.theta, ctx.phi
    sigL, sigU, dw = system.sigma_lower, system.sigma_upper, system.delta_w
    dx, dy, tiny = ls.dx, ls.dy, ls.geometry.tiny
    acc1, ok_s = ls.full_accepted, ls.soc_accepted
    acc = acc1 | ok_s | ls.backtrack_accepted
    a_bt, finb = ls.alpha, ls.trial_finite
    use_soc = (~acc1) & ok_s
    dxA = jnp.where(use_soc, ls.soc_dx, dx)
    dyA = jnp.where(use_soc, ls.soc_dy, dy)
    aA = jnp.where(use_soc, ls.soc_alpha, a_bt)
    zA = jnp.where(use_soc, ls.soc_z, ls.trial_z)
    fA = jnp.where(use_soc, ls.soc_f, ls.trial_f)
    cA = jnp.where(use_soc, ls.soc_c, ls.trial_c)
    ftA = jnp.where(use_soc, ls.soc_f_type, ls.trial_f_type) | (tiny & acc1)

    dzl = jnp.where(hasL, mu / dL - zl - sigL * dxA, 0.0)
    dzu = jnp.where(hasU, mu / dU - zu + sigU * dxA, 0.0)
    az = jnp.minimum(
        fraction_to_boundary_dual(zl, dzl, hasL, tau), fraction_to_boundary_dual(zu, dzu, hasU, tau)
    )
    dLn, dUn = problem.distances(zA)
    ks = opt.kappa_sigma
    zln = jnp.where(hasL, jnp.clip(zl + az * dzl, mu / (ks * dLn), ks * mu / dLn), 0.0)
    zun = jnp.where(hasU, jnp.clip(zu + az * dzu, mu / (ks * dUn), ks * mu / dUn), 0.0)
    good = dataclasses.replace(
        st,
        z=zA,
        y=y + aA * dyA,
        z_lower=zln,
        z_upper=zun,
        f=fA,
        c=cA,
        alpha_primal=aA,
        alpha_dual=az,
        step_norm=amax(dxA),
        delta_w_used=dw,
    )
    aug = dataclasses.replace(good, filter=augmented(good.filter, theta, phi))
    good = jax.tree_util.tree_map(lambda a_, b_: jnp.where(ftA, a_, b_), good, aug)

    bad = enter_restoration(st, theta, phi, mu, a_bt, dx, dw, finb)
    out = jax.tree_util.tree_map(lambda a_, b_: jnp.where(acc, a_, b_), good, bad)
    out = dataclasses.replace(out, delta_w_last=jnp.where(dw > 0, dw, st.delta_w_last))
    return dataclasses.replace(
        out, status=jnp.where(system.inertia_ok, out.status, Status.LINEAR_SOLVER_FAILED)
    )


def take_step(problem, opt, st, info, mu, idle):
    """The state after one iteration of ``st``'s mode (normal, restoration,
    multiplier estimate) at barrier parameter ``mu``.  ``idle``: the step
    will be discarded (see `loop`): one factorisation and one trial
    are enough."""
    system = newton_system(problem, opt, st, info, mu, idle)
    ctx = step_context(problem, opt, st, info, mu, system)
    ls = line_search(problem, opt, st, info, mu, system, ctx, idle)
    return lax.switch(
        jnp.where(st.estimate_y, 2, jnp.where(st.in_restoration, 1, 0)),
        [
            lambda: normal_update(problem, opt, st, info, ls, ctx, mu, system),
            lambda: restoration_update(problem, opt, st, ls, ctx, mu, system.delta_w),
            lambda: estimated_multipliers(st, ls.dy),
        ],
    )
