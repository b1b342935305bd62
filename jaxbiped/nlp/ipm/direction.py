"""The search direction's linear system, with inertia correction.

Three modes share one KKT solver, one factorisation site and one solve (a
copy of each per mode would be compiled otherwise):

* normal: the primal-dual Newton step of the barrier problem (Waechter &
  Biegler 2006, section 2.1), ``H + Sigma`` with ``Sigma = Z_L/(z - zl) +
  Z_U/(zu - z)``;
* restoration: a Levenberg-Marquardt step on ``0.5 ||c||^2 + mu_r *
  log-barrier`` (``H = 0``, ``delta_c = 1``, ``delta_w`` from
  ``lam = 1e-10 + 1e-3 min(1, ||c||)``; see `restoration`);
* multiplier estimate: ``(dz, y)`` of the least-squares problem ``min ||g -
  z_lower + z_upper + J^T y||`` (``H = 0``, ``Sigma = 0``, ``delta_w = 1``,
  ``delta_c = 1e-8``).

Inertia correction follows Algorithm IC of the paper: ``delta_w = 0``
first, then ``delta_w_0`` (or a third of the last one), then growth by 100
(by 8 once a perturbation has been used).  Departure: ``delta_c =
delta_c_base * mu^kappa_c > 0`` in every factorisation, not only after a
singular one, so the matrix is always quasi-definite and the Cholesky
inertia test of `linalg` is exact; the perturbation ``delta_c dy``
vanishes with the step.  The solve itself is the line search's first trial
(`line_search`), so that it is compiled once with the second-order
correction's.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax

from .._scope import part
from .problem import DTYPE


class NewtonSystem(eqx.Module):
    """The factorised system and right-hand side of an iteration's step.

    Attributes:
      factor: the KKT solver's factorisation.
      delta_w: the Hessian perturbation it was factored with.
      inertia_ok: the factorisation has the wanted inertia (False:
        ``delta_w`` exceeded ``delta_w_max``).
      sigma_lower, sigma_upper: ``z_lower / (z - zl)``, ``z_upper / (zu -
        z)`` (0 where infinite), shape ``(N,)``.
      grad_barrier: gradient of the barrier objective ``phi``.
      rhs_x, rhs_c: right-hand side ``(r_x, r_c)`` of the solve.
      grad_restoration_barrier: gradient of the restoration barrier term
        ``-mu_r log-barrier``.
    """

    factor: object
    delta_w: jax.Array
    inertia_ok: jax.Array
    sigma_lower: jax.Array
    sigma_upper: jax.Array
    grad_barrier: jax.Array
    rhs_x: jax.Array
    rhs_c: jax.Array
    grad_restoration_barrier: jax.Array


def inertia_correction(kkt_solver, opt, H, J, sigma, delta_c, delta_w_first, delta_w_last, idle):
    """Algorithm IC: factor with ``delta_w_first`` (0 for a Newton step),
    then ``delta_w_0`` (or ``max(delta_w_min, delta_w_last / 3)``), then
    grow it (x100, or x8 once a perturbation was used) until the inertia is
    right or ``delta_w > delta_w_max``.  One factorisation inside the loop,
    so it is compiled once.  ``idle``: stop after the first factorisation.
    Returns ``(delta_w, factor, inertia_ok)``."""

    @part("inertia_correction")
    def ic_body(carry):
        dw, _, _, k = carry
        first = jnp.where(
            delta_w_last == 0, opt.delta_w_0, jnp.maximum(opt.delta_w_min, delta_w_last / 3.0)
        )
        grow = jnp.where(delta_w_last == 0, 100.0, 8.0) * dw
        dw = jnp.where(k == 0, delta_w_first, jnp.where(k == 1, first, grow))
        fac, ok = kkt_solver.factor_prepared(prep, dw)
        return dw, fac, ok, k + 1

    # what does not depend on delta_w, once for all the tries (XLA does not
    # hoist it out of the loop)
    prep = kkt_solver.prepare(H, J, sigma, delta_c)
    fac_shape = jax.eval_shape(lambda: kkt_solver.factor_prepared(prep, 0.0))
    fac_init = jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), fac_shape)
    dw, fac, ok, _ = lax.while_loop(
        lambda c: (c[3] == 0) | ((~c[2]) & (c[0] <= opt.delta_w_max) & ~idle),
        ic_body,
        (jnp.asarray(0.0, DTYPE),) + fac_init + (jnp.asarray(0, jnp.int32),),
    )
    return dw, fac, ok


@part("direction")
def newton_system(problem, opt, st, info, mu, idle) -> NewtonSystem:
    """The inertia-corrected `NewtonSystem` of ``st``'s mode (normal,
    restoration, multiplier estimate) at barrier parameter ``mu``.
    ``idle``: the step will be discarded (see `loop`), so one
    factorisation is enough and the right-hand side is zero."""
    hasL, hasU = problem.has_lower, problem.has_upper
    rs, est = st.in_restoration, st.estimate_y
    J, dL, dU = info.J, info.dist_lower, info.dist_upper
    sigL = jnp.where(hasL, st.z_lower / dL, 0.0)
    sigU = jnp.where(hasU, st.z_upper / dU, 0.0)
    gphi = info.g - jnp.where(hasL, mu / dL, 0.0) + jnp.where(hasU, mu / dU, 0.0)
    mu_r = st.mu_restoration
    sig_r = mu_r * (jnp.where(hasL, 1.0 / dL**2, 0.0) + jnp.where(hasU, 1.0 / dU**2, 0.0))
    gb = -jnp.where(hasL, mu_r / dL, 0.0) + jnp.where(hasU, mu_r / dU, 0.0)
    lam = 1e-10 + 1e-3 * jnp.minimum(1.0, jnp.sqrt(jnp.sum(st.c**2)))
    H = jax.tree_util.tree_map(lambda a: jnp.where(rs | est, jnp.zeros_like(a), a), info.H)
    sigma = jnp.where(est, 0.0, jnp.where(rs, sig_r, sigL + sigU))
    dc = jnp.where(est, 1e-8, jnp.where(rs, 1.0, opt.delta_c_base * mu**opt.kappa_c))
    r_x = jnp.where(
        est, -(info.g - st.z_lower + st.z_upper), jnp.where(rs, -gb, -(gphi + info.JTy))
    )
    r_c = jnp.where(est, 0.0, -st.c)
    # an idle member's zero right-hand side ends GMRES at once, instead
    # of holding the batch's Krylov loop
    r_x, r_c = jnp.where(idle, 0.0, r_x), jnp.where(idle, 0.0, r_c)
    dw_first = jnp.where(est, 1.0, jnp.where(rs, lam, 0.0))
    dw, fac, ok = inertia_correction(
        opt.kkt_solver, opt, H, J, sigma, dc, dw_first, st.delta_w_last, idle
    )
    return NewtonSystem(
        factor=fac,
        delta_w=dw,
        inertia_ok=ok,
        sigma_lower=sigL,
        sigma_upper=sigU,
        grad_barrier=gphi,
        rhs_x=r_x,
        rhs_c=r_c,
        grad_restoration_barrier=gb,
    )
