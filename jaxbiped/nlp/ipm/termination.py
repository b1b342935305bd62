"""Optimality measures and the termination tests.

The scaled optimality error is IPOPT's (Waechter & Biegler 2006, section 2.1)::

    E_mu = max(||grad L||_inf / s_d, ||c||_inf, ||Z X e - mu e||_inf / s_c)

with ``s_d``, ``s_c`` the multiplier-size scalings (``s_max`` of the
options).  As in IPOPT, ``converged`` needs ``E_0 <= tol`` and the unscaled
tolerances: dual infeasibility ``<= dual_inf_tol``, complementarity ``<=
compl_inf_tol`` and, in place of IPOPT's ``constr_viol_tol``, the largest
violation of the original constraints *and bounds* ``<= feas_tol``
(absolute).

IPOPT's acceptable level: an iterate is *acceptable* when ``E_0 <=
acceptable_tol`` and, unscaled, its dual infeasibility, violation and
complementarity are below the ``acceptable_*`` tolerances; after
``acceptable_iter`` acceptable iterates in a row the solve stops with status
``acceptable``.  Departure: only iterates at the barrier parameter's floor
count (IPOPT counts every one), so a solve still lowering ``mu`` toward
convergence is never cut short; a solve that reaches the floor and then
only creeps (a problem without multipliers at its solution, HS13) or
stalls just above ``tol`` stops with an honest status instead of running
to ``max_iter``.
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


def acceptable(measures, violation, obj_scale, opt):
    """The acceptable-level test of one iterate (IPOPT's ``acceptable_*``
    tolerances; ``violation``: of the original constraints and bounds)."""
    return (
        (measures.error(0.0) <= opt.acceptable_tol)
        & (violation <= opt.acceptable_constr_viol_tol)
        & (measures.dual / obj_scale <= opt.acceptable_dual_inf_tol)
        & (measures.complementarity(0.0) / obj_scale <= opt.acceptable_compl_inf_tol)
    )


def acceptable_count(count, is_acceptable, at_floor, counts):
    """The run of acceptable iterates after this one: ``count + 1`` if the
    iterate is acceptable with ``mu`` at its floor, else 0; unchanged where
    the iterate does not count (``counts`` false: a multiplier estimate or
    restoration)."""
    return jnp.where(counts, jnp.where(is_acceptable & at_floor, count + 1, 0), count)


def stop_status(is_converged, finite, z, iteration, opt, acceptable_run=0):
    """Status at an iterate, in order of precedence: converged, non-finite
    derivatives or values, ``max |z| > 1e20`` (diverging), acceptable
    (``acceptable_run``, the run of acceptable iterates, reached
    ``acceptable_iter > 0``), iteration limit; else ``RUNNING``."""
    stop_acceptable = (opt.acceptable_iter > 0) & (
        jnp.asarray(acceptable_run) >= opt.acceptable_iter
    )
    return jnp.where(
        is_converged,
        Status.CONVERGED,
        jnp.where(
            ~finite,
            Status.NONFINITE,
            jnp.where(
                amax(z) > 1e20,
                Status.DIVERGING,
                jnp.where(
                    stop_acceptable,
                    Status.ACCEPTABLE,
                    jnp.where(iteration >= opt.max_iter, Status.MAX_ITERATIONS, Status.RUNNING),
                ),
            ),
        ),
    )
