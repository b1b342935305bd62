"""Fraction to the boundary and the backtracking line search with
second-order corrections (Waechter & Biegler 2006, sections 2.3-2.4).

The search is one ``lax.while_loop`` over trial points, so that ``f``, ``c``
and the KKT solve are compiled once, not once per kind of trial:

* phase 0 solves for the direction (the `NewtonSystem`'s
  factor) and tries the full step ``alpha_max`` from the fraction-to-the-
  boundary rule;
* phase 1 tries a second-order correction when the full step was rejected
  and increased ``theta`` (never in restoration): the step solved with the
  right-hand side ``c_soc = alpha c(z) + c(trial)``, accumulated per
  further correction (IPOPT's ``c_soc``), at most ``max_soc`` of them, each
  only while ``theta`` falls by ``kappa_soc``;
* phase 2 halves the step along the direction until it is accepted, falls
  below ``alpha_min`` (normal mode; 60 trials at most) or 50 trials
  (restoration, no minimum step).

Normal mode accepts by the filter (`filter`), restoration by an
Armijo condition on ``psi = 0.5 ||c||^2 + mu_r * log-barrier``.  A
multiplier estimate stops after the solve.  Departures: no watchdog; a
direction that is tiny relative to the iterate (``max |dz_i| / (1 + |z_i|)
< 10 eps``) is accepted as it is (IPOPT's ``tiny_step_tol``); non-finite
trial points are rejected (backtracked from).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
from jax import lax

from .. import _batching
from .._scope import part
from .filter import acceptable, minimum_step
from .problem import DTYPE, amax

EPS = jnp.finfo(jnp.float64).eps
KAPPA_SOC = 0.99  # a further correction only while theta falls this much (IPOPT kappa_soc)


def fraction_to_boundary(problem, d, dist_lower, dist_upper, tau):
    """Largest ``alpha <= 1`` with ``z + alpha d`` keeping at least the
    fraction ``1 - tau`` of each finite bound's distance ``dist_lower`` /
    ``dist_upper``."""
    hasL, hasU = problem.has_lower, problem.has_upper
    aL = jnp.where(hasL & (d < 0), -tau * dist_lower / jnp.where(d < 0, d, -1.0), jnp.inf)
    aU = jnp.where(hasU & (d > 0), tau * dist_upper / jnp.where(d > 0, d, 1.0), jnp.inf)
    return jnp.minimum(1.0, jnp.minimum(jnp.min(aL, initial=jnp.inf), jnp.min(aU, initial=jnp.inf)))


def fraction_to_boundary_dual(z, dz, mask, tau):
    """Largest ``alpha <= 1`` with ``z + alpha dz >= (1 - tau) z`` where
    ``mask`` (the bound multipliers' step)."""
    a = jnp.where(mask & (dz < 0), -tau * z / jnp.where(dz < 0, dz, -1.0), jnp.inf)
    return jnp.minimum(1.0, jnp.min(a, initial=jnp.inf))


class StepContext(eqx.Module):
    """Quantities of the current point that every trial is measured against.

    Attributes:
      tau: fraction-to-the-boundary parameter ``max(tau_min, 1 - mu)``
        (``mu_r`` in restoration).
      theta: ``sum |c|`` at the current point.
      phi: barrier objective at the current point.
      psi: restoration merit ``0.5 ||c||^2 - mu_r log_sum``.
      grad_psi: its gradient, shape ``(N,)``.
      max_backtracks: 60 (normal) or 49 (restoration).
    """

    tau: jax.Array
    theta: jax.Array
    phi: jax.Array
    psi: jax.Array
    grad_psi: jax.Array
    max_backtracks: jax.Array


class StepGeometry(eqx.Module):
    """What the line search needs to know about a direction ``dz``.

    Attributes:
      alpha_max: the fraction-to-the-boundary step.
      alpha_min: smallest step tried (0 in restoration).
      phi_slope: directional derivative ``grad phi . dz``.
      phi_descent: ``max(-phi_slope, 1e-300)``.
      psi_slope: ``grad psi . dz`` (restoration).
      tiny: ``dz`` is negligible relative to ``z`` (normal mode).
    """

    alpha_max: jax.Array
    alpha_min: jax.Array
    phi_slope: jax.Array
    phi_descent: jax.Array
    psi_slope: jax.Array
    tiny: jax.Array


class LineSearchState(eqx.Module):
    """Carry of the line-search loop.

    Attributes:
      phase: next trial: 0 solve and full step, 1 second-order correction,
        2 backtracking.
      dx, dy: the direction (solved in phase 0).
      geometry: `StepGeometry` of ``dx``.
      alpha: backtracking step (``alpha_max`` until phase 2).
      full_accepted, soc_accepted, backtrack_accepted: which trial was
        accepted.
      trial_f_type, trial_z, trial_f, trial_c, trial_finite: the latest
        full or backtracking trial: f-type flag, point, ``f``, ``c`` and
        finiteness.
      backtracks: backtracking trials so far.
      soc_f_type, soc_z, soc_f, soc_c, soc_dx, soc_dy, soc_alpha: the latest
        corrected trial, its direction and step.
      soc_rhs: the next correction's constraint right-hand side
        (accumulated).
      soc_theta: ``theta`` of the latest full or corrected trial.
      soc_count: corrections tried.
    """

    phase: jax.Array
    dx: jax.Array
    dy: jax.Array
    geometry: StepGeometry
    alpha: jax.Array
    full_accepted: jax.Array
    soc_accepted: jax.Array
    backtrack_accepted: jax.Array
    trial_f_type: jax.Array
    trial_z: jax.Array
    trial_f: jax.Array
    trial_c: jax.Array
    trial_finite: jax.Array
    backtracks: jax.Array
    soc_f_type: jax.Array
    soc_z: jax.Array
    soc_f: jax.Array
    soc_c: jax.Array
    soc_dx: jax.Array
    soc_dy: jax.Array
    soc_alpha: jax.Array
    soc_rhs: jax.Array
    soc_theta: jax.Array
    soc_count: jax.Array


def step_context(problem, opt, st, info, mu, system) -> StepContext:
    """The `StepContext` of ``st`` at barrier parameter ``mu``."""
    rs, mu_r = st.in_restoration, st.mu_restoration
    tau = jnp.maximum(opt.tau_min, 1.0 - jnp.where(rs, mu_r, mu))
    theta = jnp.sum(jnp.abs(st.c))
    logs0 = problem.log_sum(st.z)
    phi = st.f - mu * logs0
    psi0 = 0.5 * jnp.sum(st.c**2) - mu_r * logs0
    g_psi = opt.derivatives.jac_t_vec(info.J, st.c) + system.grad_restoration_barrier
    # restoration backtracks at most 50 trials, with no minimum step
    kmax = jnp.where(rs, 49, 60)
    return StepContext(tau=tau, theta=theta, phi=phi, psi=psi0, grad_psi=g_psi, max_backtracks=kmax)


def line_search(problem, opt, st, info, mu, system, ctx, idle) -> LineSearchState:
    """Run the line search of ``st``'s mode; see the module docstring.
    ``idle``: the step will be discarded (see `loop`), so the first
    trial is accepted as it is."""
    rs, est = st.in_restoration, st.estimate_y
    z = st.z
    dL, dU = info.dist_lower, info.dist_upper
    fac, r_x = system.factor, system.rhs_x
    gphi = system.grad_barrier
    mu_r = st.mu_restoration
    tau, theta, phi, psi0, g_psi = ctx.tau, ctx.theta, ctx.phi, ctx.psi, ctx.grad_psi
    K = opt.kkt_solver
    m = problem.m
    i32 = jnp.int32

    def along(dx):
        gd = jnp.dot(gphi, dx)
        ngd = jnp.maximum(-gd, 1e-300)
        amin = minimum_step(gd, ngd, theta, st.theta_min)
        amax_ = fraction_to_boundary(problem, dx, dL, dU, tau)
        return StepGeometry(
            phi_slope=gd,
            phi_descent=ngd,
            alpha_max=amax_,
            alpha_min=jnp.where(rs, 0.0, jnp.maximum(amin, 1e-14)),
            tiny=(amax(dx / (1.0 + jnp.abs(z))) < 10 * EPS) & ~rs,
            psi_slope=jnp.dot(g_psi, dx),
        )

    def accept(geo, th_t, ph_t, ps_t, fin_t, a):
        """``(accepted, f_type)`` of a trial with ``theta, phi, psi`` and
        finiteness ``th_t, ph_t, ps_t, fin_t`` at step ``a``."""
        ok_, f_type, armijo = acceptable(
            st.filter,
            theta,
            phi,
            th_t,
            ph_t,
            fin_t,
            a,
            geo.phi_slope,
            geo.phi_descent,
            st.theta_min,
            st.theta_max,
        )
        ok_r = fin_t & (ps_t <= psi0 + 1e-4 * a * jnp.minimum(geo.psi_slope, 0.0))
        return jnp.where(rs, ok_r, ok_), f_type & armijo & ~rs

    @part("trial_point")
    def trial(a, d):
        zt = z + a * d
        ft, ct, tht, fint = problem.evaluate(zt, st.obj_scale, st.con_scale)
        lg = problem.log_sum(zt)
        pht = ft - mu * lg
        pst = 0.5 * jnp.sum(ct**2) - mu_r * lg
        fint = fint & jnp.isfinite(jnp.where(rs, pst, pht))
        return zt, ft, ct, tht, pht, pst, fint

    def more(c):
        return ~(c.full_accepted | c.soc_accepted | c.backtrack_accepted) & (
            (c.phase < 2)
            | ((0.5 * c.alpha >= c.geometry.alpha_min) & (c.backtracks < ctx.max_backtracks))
        )

    @part("line_search")
    def body(c):
        ph = c.phase
        full, soc, bt = ph == 0, ph == 1, ph == 2
        # `any_cond`: under vmap, backtracking trials skip the solve (an
        # idle member never gets past the first trial)
        r_c = jnp.where(full, system.rhs_c, -c.soc_rhs)
        dx_n, dy_n = _batching.any_cond(
            ph <= 1,
            lambda f_, rx, rc, *_: K.solve(f_, rx, rc),
            lambda *o: (o[3], o[4]),
            fac,
            r_x,
            r_c,
            c.soc_dx,
            c.soc_dy,
        )
        dx, dy = jnp.where(full, dx_n, c.dx), jnp.where(full, dy_n, c.dy)
        geo = jax.tree_util.tree_map(
            lambda a_, b_: jnp.where(full, a_, b_), along(dx_n), c.geometry
        )
        amax_ = geo.alpha_max
        dxs, dys = jnp.where(soc, dx_n, c.soc_dx), jnp.where(soc, dy_n, c.soc_dy)
        a_s = jnp.where(soc, fraction_to_boundary(problem, dxs, dL, dU, tau), c.soc_alpha)
        a_t = jnp.where(full, amax_, jnp.where(soc, a_s, 0.5 * c.alpha))
        zt, ft, ct, tht, pht, pst, fint = trial(a_t, jnp.where(soc, dxs, dx))
        acc_t, fty_t = accept(geo, tht, pht, pst, fint, jnp.where(bt, a_t, amax_))
        # the corrected trial leaves the backtracking state alone
        acc1 = jnp.where(full, acc_t | (geo.tiny & fint) | est | idle, c.full_accepted)
        need_soc = (~acc1) & fint & (tht >= theta) & (m > 0) & ~rs & (opt.max_soc > 0)
        # another correction while they keep reducing theta (IPOPT's rule)
        more_soc = (
            soc & ~acc_t & fint & (c.soc_count + 1 < opt.max_soc) & (tht <= KAPPA_SOC * c.soc_theta)
        )
        return LineSearchState(
            phase=jnp.where((full & need_soc) | more_soc, 1, 2).astype(i32),
            dx=dx,
            dy=dy,
            geometry=geo,
            alpha=jnp.where(full, amax_, jnp.where(bt, a_t, c.alpha)),
            full_accepted=acc1,
            soc_accepted=jnp.where(soc, acc_t, c.soc_accepted),
            backtrack_accepted=jnp.where(bt, acc_t, c.backtrack_accepted),
            trial_f_type=jnp.where(soc, c.trial_f_type, fty_t),
            trial_z=jnp.where(soc, c.trial_z, zt),
            trial_f=jnp.where(soc, c.trial_f, ft),
            trial_c=jnp.where(soc, c.trial_c, ct),
            trial_finite=jnp.where(soc, c.trial_finite, fint),
            backtracks=c.backtracks + jnp.where(bt, 1, 0),
            soc_f_type=jnp.where(soc, fty_t, c.soc_f_type),
            soc_z=jnp.where(soc, zt, c.soc_z),
            soc_f=jnp.where(soc, ft, c.soc_f),
            soc_c=jnp.where(soc, ct, c.soc_c),
            soc_dx=dxs,
            soc_dy=dys,
            soc_alpha=a_s,
            soc_rhs=jnp.where(
                full, amax_ * st.c + ct, jnp.where(soc, a_s * c.soc_rhs + ct, c.soc_rhs)
            ),
            soc_theta=jnp.where(full | soc, tht, c.soc_theta),
            soc_count=c.soc_count + jnp.where(soc, 1, 0),
        )

    false = jnp.asarray(False)
    zero_x, zero_c = jnp.zeros(problem.size, DTYPE), jnp.zeros(m, DTYPE)
    return lax.while_loop(
        more,
        body,
        LineSearchState(
            phase=jnp.asarray(0, i32),
            dx=zero_x,
            dy=zero_c,
            geometry=along(zero_x),
            alpha=jnp.asarray(0.0, DTYPE),
            full_accepted=false,
            soc_accepted=false,
            backtrack_accepted=false,
            trial_f_type=false,
            trial_z=z,
            trial_f=st.f,
            trial_c=st.c,
            trial_finite=jnp.asarray(True),
            backtracks=jnp.asarray(0, i32),
            soc_f_type=false,
            soc_z=z,
            soc_f=st.f,
            soc_c=st.c,
            soc_dx=zero_x,
            soc_dy=zero_c,
            soc_alpha=jnp.asarray(0.0, DTYPE),
            soc_rhs=zero_c,
            soc_theta=jnp.asarray(0.0, DTYPE),
            soc_count=jnp.asarray(0, i32),
        ),
    )
