"""Optimality measures and the termination tests.

The scaled optimality error is IPOPT's (Waechter & Biegler 2006, section 2.1)::

    E_mu = max(||grad L||_inf / s_d, ||c||_inf, ||Z X e - mu e||_inf / s_c)

with ``s_d``, ``s_c`` the multiplier-size scalings (``s_max`` of the
options).  As in IPOPT, ``converged`` needs ``E_0 <= tol`` and the unscaled
tolerances: dual infeasibility ``<= dual_inf_tol``, complementarity ``<=
compl_inf_tol`` and, in place of IPOPT's ``constr_viol_tol``, the largest
violation of the original constraints *and bounds* ``<= feas_tol``
(absolute).  Departure: no "acceptable" termination level.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from .._results import Status
from .problem import amax


class OptimalityMeasures(eqx.Module):
    """The parts of the scaled optimality error at an iterate.

    Attributes:
      dual: ``||grad_z L||_inf`` of the scaled problem.
      primal: ``||c||_inf`` (scaled).
      dual_scale, compl_scale: ``s_d``, ``s_c`` (>= 1).
      compl_lower, compl_upper: ``z_lower * (z - zl)``, ``z_upper * (zu -
        z)``, 0 where the bound is infinite.
      has_lower, has_upper: which bounds are finite.
    """

    dual: jax.Array
    primal: jax.Array
    dual_scale: jax.Array
    compl_scale: jax.Array
    compl_lower: jax.Array
    compl_upper: jax.Array
    has_lower: jax.Array
    has_upper: jax.Array

    def complementarity(self, mu):
        """``||Z X e - mu e||_inf`` over the finite bounds."""
        return jnp.maximum(
            amax(jnp.where(self.has_lower, self.compl_lower - mu, 0.0)),
            amax(jnp.where(self.has_upper, self.compl_upper - mu, 0.0)),
        )

    def error(self, mu):
        """The scaled optimality error ``E_mu``."""
        return jnp.maximum(
            jnp.maximum(self.dual / self.dual_scale, self.primal),
            self.complementarity(mu) / self.compl_scale,
        )


def optimality_measures(problem, opt, st, g, JTy, dL, dU) -> OptimalityMeasures:
    """`OptimalityMeasures` at ``st``, from the scaled gradient ``g``,
    ``J^T y`` and the bound distances."""
    hasL, hasU = problem.has_lower, problem.has_upper
    y, zl, zu, nb = st.y, st.z_lower, st.z_upper, problem.n_bounds
    rd = g + JTy - zl + zu
    cL, cU = jnp.where(hasL, zl * dL, 0.0), jnp.where(hasU, zu * dU, 0.0)
    sd = (
        jnp.maximum(
            opt.s_max,
            (jnp.sum(jnp.abs(y)) + jnp.sum(zl) + jnp.sum(zu)) / jnp.maximum(1, problem.m + nb),
        )
        / opt.s_max
    )
    sc = jnp.maximum(opt.s_max, (jnp.sum(zl) + jnp.sum(zu)) / nb) / opt.s_max
    dual, primal = amax(rd), amax(st.c)
    return OptimalityMeasures(
        dual=dual,
        primal=primal,
        dual_scale=sd,
        compl_scale=sc,
        compl_lower=cL,
        compl_upper=cU,
        has_lower=hasL,
        has_upper=hasU,
    )


def converged(measures, violation, obj_scale, opt):
    """The convergence test: ``E_0 <= tol`` and the unscaled tolerances
    (``violation``: of the original constraints and bounds)."""
    return (
        (measures.error(0.0) <= opt.tol)
        & (violation <= opt.feas_tol)
        & (measures.dual / obj_scale <= opt.dual_inf_tol)
        & (measures.complementarity(0.0) / obj_scale <= opt.compl_inf_tol)
    )


def stop_status(is_converged, finite, z, iteration, opt):
    """Status at an iterate, in order of precedence: converged, non-finite
    derivatives or values, ``max |z| > 1e20`` (diverging), iteration limit;
    else ``RUNNING``."""
    return jnp.where(
        is_converged,
        Status.CONVERGED,
        jnp.where(
            ~finite,
            Status.NONFINITE,
            jnp.where(
                amax(z) > 1e20,
                Status.DIVERGING,
                jnp.where(iteration >= opt.max_iter, Status.MAX_ITERATIONS, Status.RUNNING),
            ),
        ),
    )
