"""The restoration phase: entry, one iteration's update, and exit.

When the filter line search fails, the current point goes into the filter
and restoration starts.  Departure from IPOPT, whose restoration phase
solves an l1-penalty NLP: here each restoration iteration is a
Levenberg-Marquardt step on ``psi = 0.5 ||c||^2 + mu_r * log-barrier``
(`direction`; ``H = 0``, ``delta_c = 1``) with Armijo backtracking on
``psi`` (`line_search`) and a barrier ``mu_r`` that shrinks by 10 per
iteration down to 1e-12.  It exits when ``theta <= kappa_resto *
theta_entry`` and the filter accepts the point; the bound multipliers are
then reset to ``mu / distance`` and ``y`` is estimated by least squares.
It declares:

* ``infeasible`` when ``theta`` stalls (5 iterations with relative decrease
  below 1e-6) after ``mu_r`` reached its floor, at a point whose violation
  exceeds ``1e3 feas_tol`` (a stall at a nearly feasible point is a failure
  of the method, not evidence of infeasibility);
* ``restoration_failed`` after ``max_resto_iter`` iterations;
* ``line_search_failed`` at a feasible point where no step is accepted.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from .._results import Status
from .._scope import part
from .problem import DTYPE, amax

KAPPA_RESTO = 0.9  # required reduction of theta to leave restoration (IPOPT kappa_resto)


def enter_restoration(st, theta, phi, mu, alpha, dx, delta_w, trial_finite):
    """The state entering restoration from ``st`` after a failed line search:
    ``(theta, phi)`` added to the filter; ``nonfinite`` if the last trial
    point was not finite.  ``alpha``, ``dx``, ``delta_w``: the failed
    search's last step, direction and Hessian perturbation (recorded)."""
    i32 = jnp.int32
    bad = dataclasses.replace(st, filter=st.filter.add(theta, phi))
    bad = dataclasses.replace(
        bad,
        in_restoration=jnp.asarray(True),
        restoration_theta0=theta,
        mu_restoration=mu,
        stall_count=jnp.asarray(0, i32),
        restoration_iter=jnp.asarray(0, i32),
        alpha_primal=alpha,
        alpha_dual=jnp.asarray(0.0, DTYPE),
        step_norm=amax(dx),
        delta_w_used=delta_w,
    )
    return dataclasses.replace(bad, status=jnp.where(trial_finite, bad.status, Status.NONFINITE))


@part("restoration_step")
def restoration_update(problem, opt, st, ls, ctx, mu, delta_w):
    """The state after one restoration iteration (line search ``ls``): the
    accepted trial point (or the current one), the stall counter, exit or a
    failure status."""
    hasL, hasU = problem.has_lower, problem.has_upper
    theta, mu_r = ctx.theta, st.mu_restoration
    ok_ = ls.full_accepted | ls.backtrack_accepted
    a = ls.alpha
    zt = jnp.where(ok_, ls.trial_z, st.z)
    ft = jnp.where(ok_, ls.trial_f, st.f)
    ct = jnp.where(ok_, ls.trial_c, st.c)
    th_new = jnp.sum(jnp.abs(ct))
    stalled = th_new >= (1.0 - 1e-6) * theta
    stall = jnp.where(stalled, st.stall_count + 1, 0)
    mu_r_new = jnp.maximum(0.1 * mu_r, 1e-12)
    exit_ = (th_new <= KAPPA_RESTO * st.restoration_theta0) & ~st.filter.contains(
        th_new, problem.barrier(ft, zt, mu)
    )
    infeas = (
        (stall >= 5)
        & (mu_r <= 1e-11)
        & (problem.violation(zt, ct, st.con_scale) > 1e3 * opt.feas_tol)
        & ~exit_
    )
    status = jnp.where(infeas, Status.INFEASIBLE, st.status)
    status = jnp.where(
        (st.restoration_iter + 1 >= opt.max_resto_iter) & ~exit_ & ~infeas,
        Status.RESTORATION_FAILED,
        status,
    )
    # Already feasible, yet neither the filter nor the restoration line
    # search accepts any step: nothing left to try.
    stuck = (~ok_) & (amax(st.c) <= 0.1 * opt.feas_tol) & ~exit_
    status = jnp.where(stuck, Status.LINE_SEARCH_FAILED, status)
    dLn, dUn = problem.distances(zt)
    zl_ = jnp.where(exit_, jnp.where(hasL, mu / dLn, 0.0), st.z_lower)
    zu_ = jnp.where(exit_, jnp.where(hasU, mu / dUn, 0.0), st.z_upper)
    return dataclasses.replace(
        st,
        z=zt,
        f=ft,
        c=ct,
        z_lower=zl_,
        z_upper=zu_,
        mu_restoration=mu_r_new,
        stall_count=stall,
        restoration_iter=st.restoration_iter + 1,
        in_restoration=~exit_,
        estimate_y=exit_,
        status=status,
        alpha_primal=a,
        alpha_dual=jnp.asarray(0.0, DTYPE),
        step_norm=amax(ls.dx),
        delta_w_used=delta_w,
    )
