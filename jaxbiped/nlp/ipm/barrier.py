"""Monotone (Fiacco-McCormick) barrier update (Waechter & Biegler 2006,
section 2.1).

While the barrier problem's scaled error ``E_mu <= kappa_eps * mu``,

    mu <- max(mu_floor, min(kappa_mu * mu, mu ** theta_mu)),

at most 8 decreases per iteration, with ``mu_floor = min(tol,
compl_inf_tol) / 10`` (IPOPT: ``tol / 10``, here also below the
complementarity tolerance so that convergence is reachable).  The caller
resets the filter when ``mu`` changes; ``mu`` is kept in restoration and in
a multiplier estimate.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import lax


def barrier_floor(opt) -> float:
    """The smallest barrier parameter the update reaches."""
    return min(opt.tol, opt.compl_inf_tol) / 10.0


def decreased(mu, opt):
    """One decrease of the rule: ``max(mu_floor, min(kappa_mu mu, mu^theta_mu))``."""
    return jnp.maximum(barrier_floor(opt), jnp.minimum(opt.kappa_mu * mu, mu**opt.theta_mu))


def update_barrier(mu, error, opt):
    """``mu`` after the monotone update; ``error(mu)``: the scaled optimality
    error ``E_mu`` of the current iterate."""
    mu_floor = barrier_floor(opt)

    def body(c):
        mu_, k = c
        return decreased(mu_, opt), k + 1

    mu_new, _ = lax.while_loop(
        lambda c: (c[1] < 8) & (error(c[0]) <= opt.kappa_eps * c[0]) & (c[0] > mu_floor),
        body,
        (mu, jnp.asarray(0, jnp.int32)),
    )
    return mu_new
