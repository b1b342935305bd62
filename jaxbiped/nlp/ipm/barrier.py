"""Monotone (Fiacco-McCormick) barrier update (Waechter & Biegler 2006,
section 2.1).

While the barrier problem's scaled error ``E_mu <= kappa_eps * mu``,

    mu <- max(mu_floor, min(kappa_mu * mu, mu ** theta_mu)),

at most 8 decreases per iteration, with ``mu_floor = min(tol,
obj_scale * compl_inf_tol) / 10``: like IPOPT's (whose divisor is
``barrier_tol_factor + 1 = 11``), the unscaled complementarity tolerance is
carried into the scaled problem, so that a strongly scaled-down objective
(HS99's, ``obj_scale`` 4e-7) can still meet it.  The caller
resets the filter when ``mu`` changes; ``mu`` is kept in restoration and in
a multiplier estimate.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import lax


def barrier_floor(opt, obj_scale=1.0):
    """The smallest barrier parameter the update reaches (``obj_scale``: the
    objective's scaling factor, <= 1; a float gives a float)."""
    if isinstance(obj_scale, int | float):
        return min(opt.tol, obj_scale * opt.compl_inf_tol) / 10.0
    return jnp.minimum(opt.tol, obj_scale * opt.compl_inf_tol) / 10.0


def decreased(mu, opt, obj_scale=1.0):
    """One decrease of the rule: ``max(mu_floor, min(kappa_mu mu, mu^theta_mu))``."""
    return jnp.maximum(
        barrier_floor(opt, obj_scale), jnp.minimum(opt.kappa_mu * mu, mu**opt.theta_mu)
    )


def update_barrier(mu, error, opt, obj_scale=1.0):
    """``mu`` after the monotone update; ``error(mu)``: the scaled optimality
    error ``E_mu`` of the current iterate."""
    mu_floor = barrier_floor(opt, obj_scale)

    def body(c):
        mu_, k = c
        return decreased(mu_, opt, obj_scale), k + 1

    mu_new, _ = lax.while_loop(
        lambda c: (c[1] < 8) & (error(c[0]) <= opt.kappa_eps * c[0]) & (c[0] > mu_floor),
        body,
        (mu, jnp.asarray(0, jnp.int32)),
    )
    return mu_new
