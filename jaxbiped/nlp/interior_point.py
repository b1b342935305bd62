"""Primal-dual interior-point method (IPOPT-style) as one ``lax.while_loop``.

Internal problem (after adding slacks ``s`` for ``ineq(x) >= 0``)::

    min_z f(z)  s.t.  c(z) = [eq(x); ineq(x) - s] = 0,  zl <= z <= zu,

with ``z = (x, s)``, ``s >= 0``.  Objective and constraint rows are scaled by
IPOPT's gradient-based factors (max gradient 100 at the start point).  Each
iteration: exact Hessian of the Lagrangian, inertia-corrected Newton step on
the barrier problem (``delta_c > 0`` always, see :mod:`.linalg`), fraction to
the boundary, filter line search with second-order corrections, monotone
Fiacco-McCormick barrier update.  If the line search fails, a restoration
phase minimises ``0.5 ||c||^2`` (Levenberg-Marquardt steps with a vanishing
barrier on the bounds) until the filter accepts the point again; if it
stalls at a positive infeasibility the problem is declared ``infeasible``.

Design notes (deviations from IPOPT, and why):

* ``delta_c = delta_c_base * mu**kappa_c > 0`` in every factorisation (IPOPT
  only adds it after detecting singularity): the KKT matrix is then always
  quasi-definite, which makes the Cholesky inertia test of :mod:`.linalg`
  exact and handles redundant constraints without a pivoting LDL^T.  The
  perturbation of the Newton step is ``delta_c * dy`` and vanishes with the
  step, so local convergence is kept.
* Restoration is not IPOPT's l1 penalty NLP but Levenberg-Marquardt steps on
  ``0.5 ||c||^2`` with a geometrically vanishing barrier ``mu_r`` on the
  bounds, solved through the same KKT solver (``H = 0``, ``delta_c = 1``).
  It exits when ``theta <= 0.9 theta_entry`` and the filter accepts the
  point; multipliers are then reset (``z = mu / slack``, least-squares ``y``).
  It declares ``infeasible`` when ``theta`` stalls (5 iterations with
  relative decrease < 1e-6) after ``mu_r`` reached its floor.
* At most ``max_soc`` second-order corrections per iteration (default 1;
  IPOPT's default is 4); no watchdog; no "acceptable" termination level.
* Non-finite trial points are rejected by the line search (backtracking);
  non-finite values at an accepted iterate end the solve as ``nonfinite``.
* Under ``vmap`` the expensive branches (Hessian, step, KKT solve of a
  trial) are `any_cond`s, which stay branches for the batch, and members
  that are done idle through the step (see `body`).

Reference: A. Waechter, L. T. Biegler, "On the implementation of an
interior-point filter line-search algorithm for large-scale nonlinear
programming", Math. Program. 106 (2006).  Code written from the paper.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

from . import _results as R
from ._scope import part
from ._batching import any_cond

_EPS = jnp.finfo(jnp.float64).eps
# Filter line-search constants (Waechter & Biegler 2006, section 2 and 3).
_GAMMA_TH, _GAMMA_PH, _DELTA, _S_TH, _S_PH = 1e-5, 1e-8, 1.0, 1.1, 2.3
_ETA_PHI, _GAMMA_ALPHA, _KAPPA_RESTO = 1e-8, 0.05, 0.9
_KAPPA_SOC = 0.99  # a further correction only while theta falls this much (IPOPT kappa_soc)


def _amax(v):
    return jnp.max(jnp.abs(v), initial=0.0)


class _State(NamedTuple):
    x: jax.Array
    y: jax.Array
    zl: jax.Array
    zu: jax.Array
    f: jax.Array  # scaled objective at x
    c: jax.Array  # scaled constraints at x
    mu: jax.Array
    filt_th: jax.Array
    filt_ph: jax.Array
    filt_n: jax.Array
    dw_last: jax.Array
    it: jax.Array
    status: jax.Array
    resto: jax.Array
    resto_th0: jax.Array
    mu_r: jax.Array
    stall: jax.Array
    resto_it: jax.Array
    reinit_y: jax.Array
    # last step, for the iteration table
    alpha_pr: jax.Array
    alpha_du: jax.Array
    dnorm: jax.Array
    dw_used: jax.Array
    # optimality measures at x (from the last `top`), reported at the end
    kkt: jax.Array
    dual_u: jax.Array
    # scaling (objective factor, row factors) and the filter's theta bounds,
    # set by the first iteration
    df: jax.Array
    Dc: jax.Array
    theta_max: jax.Array
    theta_min: jax.Array
    scaled: jax.Array  # the first `top` has set the scaling and the slacks


class _LineSearch(NamedTuple):
    """Carry of the line-search loop (see `step`)."""
    phase: jax.Array  # next: 0 solve + full step, 1 second-order correction, 2 backtracking
    dx: jax.Array  # the direction (solved in phase 0)
    dy: jax.Array
    geo: dict  # what `step.along` found for dx (amax, amin, slope, ...)
    a: jax.Array  # backtracking step (amax until phase 2)
    acc1: jax.Array  # full step accepted
    ok_s: jax.Array  # corrected step accepted
    acc: jax.Array  # backtracking step accepted
    fty: jax.Array  # f-type flag of the latest full / backtracking trial
    zb: jax.Array  # latest full / backtracking trial point, its f, c, finiteness
    fb: jax.Array
    cb: jax.Array
    finb: jax.Array
    kbt: jax.Array
    fts: jax.Array  # the corrected trial: f-type flag, point, f, c, direction, step
    zs: jax.Array
    fs: jax.Array
    cs: jax.Array
    dxs: jax.Array
    dys: jax.Array
    a_s: jax.Array
    csoc: jax.Array  # the next correction's constraint right-hand side, accumulated
    th_soc: jax.Array  # theta of the latest full or corrected trial
    nsoc: jax.Array  # corrections tried


def solve(spec, opt, x0, lower, upper, init, args, mu_init=None, bound_push=None):
    """Run the interior-point loop.  Returns a :class:`Result`.

    ``spec`` has ``fun, eq, ineq, n, m_eq, m_in``; ``init`` is ``None`` or a
    :class:`Multipliers` (warm start).  ``mu_init`` / ``bound_push``: traced
    overrides of the options' values (None: use the options).  No
    derivatives flow through here.
    """
    n, me, mi = spec.n, spec.m_eq, spec.m_in
    N, m = n + mi, me + mi
    D, K = opt.derivatives, opt.kkt_solver
    dt = jnp.float64
    x0 = jnp.asarray(x0, dt)
    lower = jnp.asarray(lower, dt)
    upper = jnp.asarray(upper, dt)

    def f_raw(z):
        return jnp.asarray(spec.fun(z[:n], *args), dt).reshape(())

    def c_raw(z):
        e, i = spec.constraints(z[:n], *args)
        return jnp.concatenate([e, i - z[n:]])

    # Bounds of z; fixed variables (lower == upper) get a tiny relaxation so
    # that the barrier is defined (like IPOPT's bound_relax_factor, applied
    # only where needed so that other bounds hold exactly).
    xl = jnp.concatenate([lower, jnp.zeros(mi, dt)])
    xu = jnp.concatenate([upper, jnp.full(mi, jnp.inf, dt)])
    fixed = (jnp.isfinite(xl) & jnp.isfinite(xu)
             & ((xu - xl) <= 1e-12 * jnp.maximum(1.0, jnp.abs(xl))))
    # absolute relaxation below feas_tol, so the reported bound violation
    # of a fixed variable never blocks convergence
    relax = jnp.where(fixed, 0.1 * opt.feas_tol, 0.0)
    xl = jnp.where(fixed, xl - relax, xl)
    xu = jnp.where(fixed, xu + relax, xu)
    hasL, hasU = jnp.isfinite(xl), jnp.isfinite(xu)
    nb = jnp.maximum(1, jnp.sum(hasL) + jnp.sum(hasU))

    warm = init is not None
    if bound_push is None:
        bound_push = opt.warm_start_bound_push if warm else opt.bound_push
    push = jnp.asarray(bound_push, dt)
    pL = push * jnp.maximum(1.0, jnp.abs(xl))
    pU = push * jnp.maximum(1.0, jnp.abs(xu))
    two = hasL & hasU
    pL = jnp.where(two, jnp.minimum(pL, push * (xu - xl)), pL)
    pU = jnp.where(two, jnp.minimum(pU, push * (xu - xl)), pU)

    def push_inside(z):
        z = jnp.where(hasL, jnp.maximum(z, xl + pL), z)
        return jnp.where(hasU, jnp.minimum(z, xu - pU), z)

    # The slacks start at the pushed ineq(x0); the first `top` sets them,
    # from the value its Jacobian pass computes (zero placeholders until then,
    # so that value is ineq(x0) exactly).
    z0 = jnp.concatenate([push_inside(jnp.concatenate([x0, jnp.zeros(mi, dt)]))[:n],
                          jnp.zeros(mi, dt)])

    # Gradient-based scaling (IPOPT nlp_scaling_method=gradient-based): the
    # objective by df, the constraint rows by Dc, from the derivatives at the
    # start point.  Those are the first iteration's, so the first `top` finds
    # the factors (`scaled_start`) and they live in the state: computing them
    # here would compile one more copy of the Jacobian.
    def objective_scale(g_raw):
        return jnp.minimum(1.0, 100.0 / jnp.maximum(_amax(g_raw), 1e-300))

    # IPOPT takes the objective's factor from the gradient at the start point
    # as given, before it is pushed into the bounds. Where the push moved it,
    # that gradient is one more evaluation, made here once; elsewhere the
    # first iteration's gradient is the same and is used.
    moved = jnp.any(z0[:n] != x0)
    df_given = lax.cond(
        moved & opt.obj_scaling,
        lambda: objective_scale(D.gradient(f_raw, jnp.concatenate([x0, jnp.zeros(mi, dt)]))),
        lambda: jnp.asarray(jnp.nan, dt))

    def scaling(g_raw, J_raw):
        df = jnp.where(moved & jnp.isfinite(df_given), df_given, objective_scale(g_raw))
        df = jnp.where(jnp.isfinite(df) & opt.obj_scaling, df, 1.0)
        Dc = jnp.minimum(1.0, 100.0 / jnp.maximum(D.jac_row_max_abs(J_raw), 1e-300))
        Dc = jnp.where(jnp.isfinite(Dc) & opt.obj_scaling, Dc, 1.0)
        return df, Dc

    def dists(z):
        return jnp.where(hasL, z - xl, 1.0), jnp.where(hasU, xu - z, 1.0)

    def log_sum(z):
        dL, dU = dists(z)
        return jnp.sum(jnp.where(hasL, jnp.log(dL), 0.0)) + jnp.sum(
            jnp.where(hasU, jnp.log(dU), 0.0))

    def barrier(f, z, mu):
        return f - mu * log_sum(z)

    def evaluate(z, st):
        """Scaled f, c at z, sum |c| and finiteness (scaling of state st)."""
        f, c = st.df * f_raw(z), st.Dc * c_raw(z)
        return f, c, jnp.sum(jnp.abs(c)), jnp.isfinite(f) & jnp.all(jnp.isfinite(c))

    mu0 = jnp.asarray(opt.mu_init if mu_init is None else mu_init, dt)
    # A warm start's multipliers are unscaled here; `scaled_start` scales them.
    if warm:
        zl0 = jnp.concatenate([init.lower, init.ineq]).astype(dt)
        zu0 = jnp.concatenate([init.upper, jnp.zeros(mi, dt)]).astype(dt)
        y0 = jnp.concatenate([init.eq, -init.ineq]).astype(dt)
        # all-zero equality multipliers carry no information: estimate them
        # by least squares, as a cold start does
        estimate_y0 = jnp.all(init.eq == 0)
    else:
        zl0 = jnp.where(hasL, 1.0, 0.0).astype(dt)
        zu0 = jnp.where(hasU, 1.0, 0.0).astype(dt)
        y0 = jnp.zeros(m, dt)
        estimate_y0 = jnp.asarray(True)
    # The least-squares estimate of y is an iteration of its own (reinit_y,
    # see `body`), made with the Newton step's factorisation and solve: a
    # separate copy would compile the Jacobian, the factorisation and the
    # solve once more.

    F = opt.max_filter
    mu_floor = min(opt.tol, opt.compl_inf_tol) / 10.0
    i32 = jnp.int32

    @part("scaling")
    def scaled_start(st, f_raw0, c_raw0, g_raw, J_raw):
        """The state of the first iteration: slacks at the pushed ineq(x0),
        f and c at the start point, the scaling applied.  ``c_raw0`` is
        ``c_raw`` at the placeholder slacks (zero), so its inequality part
        is ineq(x0)."""
        df, Dc = scaling(g_raw, J_raw)
        x = push_inside(jnp.concatenate([st.x[:n], c_raw0[me:]]))
        c = Dc * jnp.concatenate([c_raw0[:me], c_raw0[me:] - x[n:]])
        th0 = jnp.sum(jnp.abs(c))
        zl, zu, y = st.zl, st.zu, st.y
        if warm:
            floor = opt.warm_start_mult_floor * mu0
            zl = jnp.where(hasL, jnp.maximum(zl * df, floor), 0.0)
            zu = jnp.where(hasU, jnp.maximum(zu * df, floor), 0.0)
            y = y * df / Dc
        return st._replace(x=x, f=df * f_raw0, c=c, zl=zl, zu=zu, y=y, df=df, Dc=Dc,
                           scaled=jnp.asarray(True),
                           theta_max=1e4 * jnp.maximum(1.0, th0),
                           theta_min=1e-4 * jnp.maximum(1.0, th0))

    @part("iterate")
    def top(st):
        """Derivatives and optimality measures at the current iterate, and the
        state (scaled in the first iteration, where df = 1 and Dc = 1 so far)."""
        fx, g = D.value_and_gradient(lambda z: st.df * f_raw(z), st.x)
        cx, J = D.value_and_jacobian(lambda z: st.Dc * c_raw(z), st.x)
        first = ~st.scaled
        st = jax.tree_util.tree_map(lambda a, b: jnp.where(first, a, b),
                                    scaled_start(st, fx, cx, g, J), st)
        x = st.x
        g = jnp.where(first, st.df, 1.0) * g
        J = jnp.where(first, st.Dc, 1.0)[:, None] * J
        df, Dc, y, zl, zu = st.df, st.Dc, st.y, st.zl, st.zu
        dL, dU = dists(x)
        JTy = D.jac_t_vec(J, y)
        rd = g + JTy - zl + zu
        cL, cU = jnp.where(hasL, zl * dL, 0.0), jnp.where(hasU, zu * dU, 0.0)
        sd = jnp.maximum(opt.s_max, (jnp.sum(jnp.abs(y)) + jnp.sum(zl) + jnp.sum(zu))
                         / jnp.maximum(1, m + nb)) / opt.s_max
        sc = jnp.maximum(opt.s_max, (jnp.sum(zl) + jnp.sum(zu)) / nb) / opt.s_max
        dual, primal = _amax(rd), _amax(st.c)

        def comp(mu):
            return jnp.maximum(_amax(jnp.where(hasL, cL - mu, 0.0)),
                               _amax(jnp.where(hasU, cU - mu, 0.0)))

        def E(mu):
            return jnp.maximum(jnp.maximum(dual / sd, primal), comp(mu) / sc)

        viol = violation(x, st.c, Dc)
        conv = ((E(0.0) <= opt.tol) & (viol <= opt.feas_tol)
                & (dual / df <= opt.dual_inf_tol) & (comp(0.0) / df <= opt.compl_inf_tol))

        # The Hessian only feeds the next step: none is taken from a converged
        # iterate, so the last iteration of every solve skips it (one of the
        # 4-7 Hessians of a warm re-solve), nor by a multiplier estimate.
        # (`any_cond`: under vmap, the batch skips it only if no member needs it.)
        def hessian():
            return D.hessian(lambda z: df * f_raw(z) + jnp.dot(y, Dc * c_raw(z)), x)

        def no_hessian():
            # zeros of the Hessian's type, which depends on the evaluator and
            # x only: traced from a linear Lagrangian, not from a second
            # trace of the model's second derivatives (about 1 s of tracing)
            return jax.tree_util.tree_map(
                lambda a: jnp.zeros(a.shape, a.dtype),
                jax.eval_shape(lambda: D.hessian(lambda z: jnp.sum(0.0 * z), x)))

        H = any_cond(~(conv | st.reinit_y), hessian, no_hessian)
        finite = (jnp.isfinite(st.f) & jnp.all(jnp.isfinite(st.c)) & jnp.all(jnp.isfinite(g))
                  & jnp.all(jnp.array([jnp.all(jnp.isfinite(a)) for a in
                                       jax.tree_util.tree_leaves((J, H))] + [True])))
        return st, dict(g=g, J=J, H=H, JTy=JTy, finite=finite, E=E, E0=E(0.0),
                        viol=viol, conv=conv, dual_u=dual / df, dL=dL, dU=dU)

    def violation(z, c, Dc):
        craw = c / Dc
        vin = jnp.maximum(0.0, -(craw[me:] + z[n:]))
        xx = z[:n]
        vb = jnp.maximum(jnp.maximum(0.0, lower - xx), jnp.maximum(0.0, xx - upper))
        return jnp.maximum(jnp.maximum(_amax(craw[:me]), _amax(vin)), _amax(vb))

    def ftb(d, dL, dU, tau):
        aL = jnp.where(hasL & (d < 0), -tau * dL / jnp.where(d < 0, d, -1.0), jnp.inf)
        aU = jnp.where(hasU & (d > 0), tau * dU / jnp.where(d > 0, d, 1.0), jnp.inf)
        return jnp.minimum(1.0, jnp.minimum(jnp.min(aL, initial=jnp.inf),
                                            jnp.min(aU, initial=jnp.inf)))

    def ftb_z(zv, dz, mask, tau):
        a = jnp.where(mask & (dz < 0), -tau * zv / jnp.where(dz < 0, dz, -1.0), jnp.inf)
        return jnp.minimum(1.0, jnp.min(a, initial=jnp.inf))

    def in_filter(st, th, ph):
        return jnp.any((th >= st.filt_th) & (ph >= st.filt_ph))

    def add_filter(st, th, ph):
        k = st.filt_n % F
        return st._replace(filt_th=st.filt_th.at[k].set(th),
                           filt_ph=st.filt_ph.at[k].set(ph), filt_n=st.filt_n + 1)

    @part("direction")
    def direction(st, T, mu, idle):
        """The factorised system (inertia-corrected) and right-hand side of
        the Newton step of the barrier problem; in restoration, the
        Levenberg-Marquardt step on 0.5||c||^2 + mu_r * log-barrier; in a
        multiplier estimate (``st.reinit_y``), ``(dx, y)`` of the
        least-squares problem min ||g - zl + zu + J^T y||.

        All three are solves with the same KKT solver (restoration: H = 0,
        delta_c = 1, delta_w = lam; estimate: H = 0, sigma = 0, delta_w = 1,
        delta_c = 1e-8), so one factorisation site and one solve serve every
        mode: a copy of each per mode would be compiled otherwise.  ``idle``:
        the step will be discarded (see `body`), so one factorisation is
        enough and the right-hand side is zero.
        """
        rs, est = st.resto, st.reinit_y
        J, dL, dU = T["J"], T["dL"], T["dU"]
        sigL = jnp.where(hasL, st.zl / dL, 0.0)
        sigU = jnp.where(hasU, st.zu / dU, 0.0)
        gphi = T["g"] - jnp.where(hasL, mu / dL, 0.0) + jnp.where(hasU, mu / dU, 0.0)
        mu_r = st.mu_r
        sig_r = mu_r * (jnp.where(hasL, 1.0 / dL**2, 0.0) + jnp.where(hasU, 1.0 / dU**2, 0.0))
        gb = -jnp.where(hasL, mu_r / dL, 0.0) + jnp.where(hasU, mu_r / dU, 0.0)
        lam = 1e-10 + 1e-3 * jnp.minimum(1.0, jnp.sqrt(jnp.sum(st.c**2)))
        H = jax.tree_util.tree_map(lambda a: jnp.where(rs | est, jnp.zeros_like(a), a), T["H"])
        sigma = jnp.where(est, 0.0, jnp.where(rs, sig_r, sigL + sigU))
        dc = jnp.where(est, 1e-8, jnp.where(rs, 1.0, opt.delta_c_base * mu ** opt.kappa_c))
        r_x = jnp.where(est, -(T["g"] - st.zl + st.zu), jnp.where(rs, -gb, -(gphi + T["JTy"])))
        r_c = jnp.where(est, 0.0, -st.c)
        # an idle member's zero right-hand side ends GMRES at once, instead
        # of holding the batch's Krylov loop
        r_x, r_c = jnp.where(idle, 0.0, r_x), jnp.where(idle, 0.0, r_c)

        # Inertia correction (Waechter & Biegler 2006, Algorithm IC): try
        # delta_w = 0 first (restoration: lam), then grow it.  One
        # factorisation inside the loop, so it is compiled once.
        @part("inertia_correction")
        def ic_body(carry):
            dw, _, _, k = carry
            first = jnp.where(st.dw_last == 0, opt.delta_w_0,
                              jnp.maximum(opt.delta_w_min, st.dw_last / 3.0))
            grow = jnp.where(st.dw_last == 0, 100.0, 8.0) * dw
            dw = jnp.where(k == 0, jnp.where(est, 1.0, jnp.where(rs, lam, 0.0)),
                           jnp.where(k == 1, first, grow))
            fac, ok = K.factor(H, J, sigma, dw, dc)
            return dw, fac, ok, k + 1

        fac_shape = jax.eval_shape(lambda: K.factor(H, J, sigma, 0.0, dc))
        fac_init = jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), fac_shape)
        dw, fac, ok, _ = lax.while_loop(
            lambda c: (c[3] == 0) | ((~c[2]) & (c[0] <= opt.delta_w_max) & ~idle), ic_body,
            (jnp.asarray(0.0, dt),) + fac_init + (jnp.asarray(0, i32),))
        # the solve is the first trial of `step`'s loop, which also holds the
        # second-order correction's: one call site, one compiled copy
        return dict(fac=fac, dw=dw, ok=ok, sigL=sigL, sigU=sigU, gphi=gphi, r_x=r_x, r_c=r_c,
                    gb=gb)

    def step(st, T, mu, lin, idle):
        """Solve for the direction, line search along it, and the new iterate.

        Normal mode: the filter line search (full step, one second-order
        correction, backtracking), or entry into restoration when it fails.
        Restoration: Armijo backtracking on psi = 0.5||c||^2 + mu_r *
        log-barrier.  Multiplier estimate: the solve only.  All modes share
        one loop of trial points, whose first trial also solves for the
        direction, so that f, c and the solve are compiled once.  ``idle``:
        the step will be discarded (see `body`): one trial is enough.
        """
        rs, est = st.resto, st.reinit_y
        x, y, zl, zu = st.x, st.y, st.zl, st.zu
        dL, dU = T["dL"], T["dU"]
        fac, dw, ok = lin["fac"], lin["dw"], lin["ok"]
        sigL, sigU, gphi, r_x = lin["sigL"], lin["sigU"], lin["gphi"], lin["r_x"]
        mu_r = st.mu_r

        tau = jnp.maximum(opt.tau_min, 1.0 - jnp.where(rs, mu_r, mu))
        theta = jnp.sum(jnp.abs(st.c))
        logs0 = log_sum(x)
        phi = st.f - mu * logs0
        psi0 = 0.5 * jnp.sum(st.c**2) - mu_r * logs0
        g_psi = D.jac_t_vec(T["J"], st.c) + lin["gb"]
        # restoration backtracks at most 50 trials, with no minimum step
        kmax = jnp.where(rs, 49, 60)

        def along(dx):
            """What the line search needs to know about the direction dx."""
            gd = jnp.dot(gphi, dx)
            ngd = jnp.maximum(-gd, 1e-300)
            amin = jnp.where(
                gd < 0,
                _GAMMA_ALPHA * jnp.where(
                    theta <= st.theta_min,
                    jnp.minimum(jnp.minimum(_GAMMA_TH, _GAMMA_PH * theta / ngd),
                                _DELTA * theta ** _S_TH / ngd ** _S_PH),
                    jnp.minimum(_GAMMA_TH, _GAMMA_PH * theta / ngd)),
                _GAMMA_ALPHA * _GAMMA_TH)
            return dict(gd=gd, ngd=ngd, amax=ftb(dx, dL, dU, tau),
                        amin=jnp.where(rs, 0.0, jnp.maximum(amin, 1e-14)),
                        tiny=(_amax(dx / (1.0 + jnp.abs(x))) < 10 * _EPS) & ~rs,
                        slope=jnp.dot(g_psi, dx))

        def accept(L, th_t, ph_t, ps_t, fin_t, a):
            gd, ngd = L["gd"], L["ngd"]
            switching = (gd < 0) & (a * ngd ** _S_PH > _DELTA * theta ** _S_TH)
            armijo = ph_t <= phi + _ETA_PHI * a * gd
            f_type = switching & (theta <= st.theta_min)
            suff = (th_t <= (1 - _GAMMA_TH) * theta) | (ph_t <= phi - _GAMMA_PH * theta)
            ok_ = jnp.where(f_type, armijo, suff)
            ok_ = ok_ & ~in_filter(st, th_t, ph_t) & (th_t <= st.theta_max) & fin_t
            ok_r = fin_t & (ps_t <= psi0 + 1e-4 * a * jnp.minimum(L["slope"], 0.0))
            return jnp.where(rs, ok_r, ok_), f_type & armijo & ~rs

        @part("trial_point")
        def trial(a, d):
            zt = x + a * d
            ft, ct, tht, fint = evaluate(zt, st)
            lg = log_sum(zt)
            pht = ft - mu * lg
            pst = 0.5 * jnp.sum(ct**2) - mu_r * lg
            fint = fint & jnp.isfinite(jnp.where(rs, pst, pht))
            return zt, ft, ct, tht, pht, pst, fint

        # Line search as one loop of trial points, so that the functions are
        # compiled once, not once per kind of trial: phase 0 the solve and
        # the full step, phase 1 one second-order correction (when the full
        # step increased theta; never in restoration), phase 2 backtracking
        # along dx from amax.  A multiplier estimate stops after phase 0.
        def ls_more(c):
            return ~(c.acc1 | c.ok_s | c.acc) & (
                (c.phase < 2) | ((0.5 * c.a >= c.geo["amin"]) & (c.kbt < kmax)))

        @part("line_search")
        def ls_body(c):
            ph = c.phase
            full, soc, bt = ph == 0, ph == 1, ph == 2
            # phase 1's right-hand side accumulates, from the full step's
            # amax * c + c(full trial), a_s * (previous one) + c(corrected
            # trial) per further correction (IPOPT's c_soc).
            # `any_cond`: under vmap, backtracking trials skip the solve (an
            # idle member never gets past the first trial)
            r_c = jnp.where(full, lin["r_c"], -c.csoc)
            dx_n, dy_n = any_cond(ph <= 1, lambda f_, rx, rc, *_: K.solve(f_, rx, rc),
                                  lambda *o: (o[3], o[4]), fac, r_x, r_c, c.dxs, c.dys)
            dx, dy = jnp.where(full, dx_n, c.dx), jnp.where(full, dy_n, c.dy)
            L = jax.tree_util.tree_map(lambda a_, b_: jnp.where(full, a_, b_), along(dx_n),
                                       c.geo)
            amax = L["amax"]
            dxs, dys = jnp.where(soc, dx_n, c.dxs), jnp.where(soc, dy_n, c.dys)
            a_s = jnp.where(soc, ftb(dxs, dL, dU, tau), c.a_s)
            a_t = jnp.where(full, amax, jnp.where(soc, a_s, 0.5 * c.a))
            zt, ft, ct, tht, pht, pst, fint = trial(a_t, jnp.where(soc, dxs, dx))
            acc_t, fty_t = accept(L, tht, pht, pst, fint, jnp.where(bt, a_t, amax))
            # the corrected trial leaves the backtracking state alone
            acc1 = jnp.where(full, acc_t | (L["tiny"] & fint) | est | idle, c.acc1)
            need_soc = (~acc1) & fint & (tht >= theta) & (m > 0) & ~rs & (opt.max_soc > 0)
            # another correction while they keep reducing theta (IPOPT's rule)
            more_soc = (soc & ~acc_t & fint & (c.nsoc + 1 < opt.max_soc)
                        & (tht <= _KAPPA_SOC * c.th_soc))
            return _LineSearch(
                phase=jnp.where((full & need_soc) | more_soc, 1, 2).astype(i32), dx=dx, dy=dy,
                geo=L, a=jnp.where(full, amax, jnp.where(bt, a_t, c.a)), acc1=acc1,
                ok_s=jnp.where(soc, acc_t, c.ok_s), acc=jnp.where(bt, acc_t, c.acc),
                fty=jnp.where(soc, c.fty, fty_t),
                zb=jnp.where(soc, c.zb, zt), fb=jnp.where(soc, c.fb, ft),
                cb=jnp.where(soc, c.cb, ct), finb=jnp.where(soc, c.finb, fint),
                kbt=c.kbt + jnp.where(bt, 1, 0),
                fts=jnp.where(soc, fty_t, c.fts), zs=jnp.where(soc, zt, c.zs),
                fs=jnp.where(soc, ft, c.fs), cs=jnp.where(soc, ct, c.cs),
                dxs=dxs, dys=dys, a_s=a_s,
                csoc=jnp.where(full, amax * st.c + ct, jnp.where(soc, a_s * c.csoc + ct, c.csoc)),
                th_soc=jnp.where(full | soc, tht, c.th_soc),
                nsoc=c.nsoc + jnp.where(soc, 1, 0))

        false = jnp.asarray(False)
        zero_x, zero_c = jnp.zeros(N, dt), jnp.zeros(m, dt)
        ls = lax.while_loop(ls_more, ls_body, _LineSearch(
            phase=jnp.asarray(0, i32), dx=zero_x, dy=zero_c, geo=along(zero_x),
            a=jnp.asarray(0.0, dt), acc1=false, ok_s=false, acc=false,
            fty=false, zb=x, fb=st.f, cb=st.c, finb=jnp.asarray(True),
            kbt=jnp.asarray(0, i32), fts=false, zs=x, fs=st.f, cs=st.c,
            dxs=zero_x, dys=zero_c, a_s=jnp.asarray(0.0, dt), csoc=zero_c,
            th_soc=jnp.asarray(0.0, dt), nsoc=jnp.asarray(0, i32)))
        dx, dy, tiny = ls.dx, ls.dy, ls.geo["tiny"]

        @part("accept_step")
        def normal_post():
            acc1, ok_s = ls.acc1, ls.ok_s
            acc = acc1 | ok_s | ls.acc
            a_bt, finb = ls.a, ls.finb
            use_soc = (~acc1) & ok_s
            dxA = jnp.where(use_soc, ls.dxs, dx)
            dyA = jnp.where(use_soc, ls.dys, dy)
            aA = jnp.where(use_soc, ls.a_s, a_bt)
            zA = jnp.where(use_soc, ls.zs, ls.zb)
            fA = jnp.where(use_soc, ls.fs, ls.fb)
            cA = jnp.where(use_soc, ls.cs, ls.cb)
            ftA = jnp.where(use_soc, ls.fts, ls.fty) | (tiny & acc1)

            dzl = jnp.where(hasL, mu / dL - zl - sigL * dxA, 0.0)
            dzu = jnp.where(hasU, mu / dU - zu + sigU * dxA, 0.0)
            az = jnp.minimum(ftb_z(zl, dzl, hasL, tau), ftb_z(zu, dzu, hasU, tau))
            dLn, dUn = dists(zA)
            zln = jnp.where(hasL, jnp.clip(zl + az * dzl, mu / (opt.kappa_sigma * dLn),
                                           opt.kappa_sigma * mu / dLn), 0.0)
            zun = jnp.where(hasU, jnp.clip(zu + az * dzu, mu / (opt.kappa_sigma * dUn),
                                           opt.kappa_sigma * mu / dUn), 0.0)
            good = st._replace(x=zA, y=y + aA * dyA, zl=zln, zu=zun, f=fA, c=cA,
                               alpha_pr=aA, alpha_du=az, dnorm=_amax(dxA), dw_used=dw)
            aug = add_filter(good, (1 - _GAMMA_TH) * theta, phi - _GAMMA_PH * theta)
            good = jax.tree_util.tree_map(lambda a_, b_: jnp.where(ftA, a_, b_), good, aug)

            # Line-search failure: enter restoration (current point into filter).
            bad = add_filter(st, theta, phi)._replace(
                resto=jnp.asarray(True), resto_th0=theta, mu_r=mu,
                stall=jnp.asarray(0, i32), resto_it=jnp.asarray(0, i32), alpha_pr=a_bt,
                alpha_du=jnp.asarray(0.0, dt), dnorm=_amax(dx), dw_used=dw)
            bad = bad._replace(status=jnp.where(finb, bad.status, R.NONFINITE))
            out = jax.tree_util.tree_map(lambda a_, b_: jnp.where(acc, a_, b_), good, bad)
            out = out._replace(dw_last=jnp.where(dw > 0, dw, st.dw_last))
            return out._replace(status=jnp.where(ok, out.status, R.LINEAR_SOLVER_FAILED))

        @part("restoration_step")
        def resto_post():
            # One Levenberg-Marquardt step on psi (the direction's dx).
            ok_ = ls.acc1 | ls.acc
            a = ls.a
            zt = jnp.where(ok_, ls.zb, x)
            ft = jnp.where(ok_, ls.fb, st.f)
            ct = jnp.where(ok_, ls.cb, st.c)
            th_new = jnp.sum(jnp.abs(ct))
            stalled = th_new >= (1.0 - 1e-6) * theta
            stall = jnp.where(stalled, st.stall + 1, 0)
            mu_r_new = jnp.maximum(0.1 * mu_r, 1e-12)
            exit_ = (th_new <= _KAPPA_RESTO * st.resto_th0) & ~in_filter(
                st, th_new, barrier(ft, zt, mu))
            # A stall at a nearly feasible point (violation ~1e-7, seen on the
            # gait problem) is a failure of the method, not evidence of
            # infeasibility.
            infeas = ((stall >= 5) & (mu_r <= 1e-11)
                      & (violation(zt, ct, st.Dc) > 1e3 * opt.feas_tol) & ~exit_)
            status = jnp.where(infeas, R.INFEASIBLE, st.status)
            status = jnp.where((st.resto_it + 1 >= opt.max_resto_iter) & ~exit_ & ~infeas,
                               R.RESTORATION_FAILED, status)
            # Already feasible, yet neither the filter nor the restoration line
            # search accepts any step: nothing left to try.
            stuck = (~ok_) & (_amax(st.c) <= 0.1 * opt.feas_tol) & ~exit_
            status = jnp.where(stuck, R.LINE_SEARCH_FAILED, status)
            dLn, dUn = dists(zt)
            zl_ = jnp.where(exit_, jnp.where(hasL, mu / dLn, 0.0), st.zl)
            zu_ = jnp.where(exit_, jnp.where(hasU, mu / dUn, 0.0), st.zu)
            return st._replace(x=zt, f=ft, c=ct, zl=zl_, zu=zu_, mu_r=mu_r_new, stall=stall,
                               resto_it=st.resto_it + 1, resto=~exit_, reinit_y=exit_,
                               status=status, alpha_pr=a, alpha_du=jnp.asarray(0.0, dt),
                               dnorm=_amax(dx), dw_used=dw)

        @part("multiplier_estimate")
        def estimate_post():
            # The multiplier estimate: y from the least-squares solve (zero if
            # it is implausible); no step, no iteration counted.
            bad = (_amax(dy) > 1e3) | ~jnp.all(jnp.isfinite(dy))
            return st._replace(y=jnp.where(bad, 0.0, dy), reinit_y=jnp.asarray(False))

        return lax.switch(jnp.where(est, 2, jnp.where(rs, 1, 0)),
                          [normal_post, resto_post, estimate_post])

    def body(st):
        st, T = top(st)
        est = st.reinit_y
        st = st._replace(kkt=T["E0"], dual_u=T["dual_u"])

        def table_row():
            jax.debug.print(
                "{it:4d} {r:1d} {f: .7e} {pr:.2e} {du:.2e} {lmu:5.1f} {d:.2e} {lrg:5.1f} "
                "{adu:.2e} {apr:.2e}", it=st.it, r=jnp.where(st.resto, 1, 0),
                f=st.f / st.df, pr=T["viol"], du=T["dual_u"], lmu=jnp.log10(st.mu),
                d=st.dnorm, lrg=jnp.log10(jnp.maximum(st.dw_used, 1e-99)),
                adu=st.alpha_du, apr=st.alpha_pr, ordered=True)

        if opt.verbose:
            lax.cond(est, lambda: None, table_row)
        # Monotone barrier update, possibly several decreases at once.
        def mu_body(c):
            mu_, k = c
            return jnp.maximum(mu_floor, jnp.minimum(opt.kappa_mu * mu_, mu_**opt.theta_mu)), k + 1

        mu_new, _ = lax.while_loop(
            lambda c: (c[1] < 8) & (T["E"](c[0]) <= opt.kappa_eps * c[0]) & (c[0] > mu_floor),
            mu_body, (st.mu, jnp.asarray(0, i32)))
        mu_new = jnp.where(st.resto | est, st.mu, mu_new)
        changed = mu_new < st.mu
        st = st._replace(
            mu=mu_new,
            filt_th=jnp.where(changed, jnp.inf, st.filt_th),
            filt_ph=jnp.where(changed, jnp.inf, st.filt_ph),
            filt_n=jnp.where(changed, 0, st.filt_n))
        stop = jnp.where(T["conv"], R.CONVERGED,
                         jnp.where(~T["finite"], R.NONFINITE,
                                   jnp.where(_amax(st.x) > 1e20, R.DIVERGING,
                                             jnp.where(st.it >= opt.max_iter,
                                                       R.MAX_ITERATIONS, R.RUNNING))))
        Ta = {k: v for k, v in T.items() if k != "E"}
        # a multiplier estimate's iteration only estimates: the next one,
        # with those multipliers, tests for convergence and failure
        stop = jnp.where(est, R.RUNNING, stop)
        done = stop != R.RUNNING

        def advance():
            new = step(st, Ta, mu_new, direction(st, Ta, mu_new, done), done)
            return new._replace(it=jnp.where(est, st.it, st.it + 1))

        # The last pass of every solve (converged or stopped) takes no step:
        # skip its factorisation, solve and line search (a warm re-solve of
        # 1-6 iterations spent one of its 2-7 of each there).  Under vmap
        # `advance` runs for every member while any is running (`any_cond`,
        # which, unlike a cond turned select, leaves constants unbatched), and
        # its result is discarded for members that are done: `done` tells its
        # loops to stop after one pass, or a finished member's line search (on
        # a zero Hessian, see `top`) would backtrack up to 60 times and hold
        # the whole batch.
        out = any_cond(~done, advance, lambda: st)
        return out._replace(status=jnp.where(done, stop, out.status))

    st0 = _State(
        x=z0, y=y0, zl=zl0, zu=zu0, f=jnp.asarray(0.0, dt), c=jnp.zeros(m, dt), mu=mu0,
        df=jnp.asarray(1.0, dt), Dc=jnp.ones(m, dt), theta_max=jnp.asarray(jnp.inf, dt),
        theta_min=jnp.asarray(0.0, dt), scaled=jnp.asarray(False),
        filt_th=jnp.full(F, jnp.inf, dt), filt_ph=jnp.full(F, jnp.inf, dt),
        filt_n=jnp.asarray(0, i32), dw_last=jnp.asarray(0.0, dt), it=jnp.asarray(0, i32),
        status=jnp.asarray(R.RUNNING, i32), resto=jnp.asarray(False),
        resto_th0=jnp.asarray(0.0, dt), mu_r=mu0, stall=jnp.asarray(0, i32),
        resto_it=jnp.asarray(0, i32), reinit_y=estimate_y0,
        alpha_pr=jnp.asarray(0.0, dt), alpha_du=jnp.asarray(0.0, dt),
        dnorm=jnp.asarray(0.0, dt), dw_used=jnp.asarray(0.0, dt),
        kkt=jnp.asarray(jnp.inf, dt), dual_u=jnp.asarray(jnp.inf, dt))
    if opt.verbose:
        jax.debug.print("iter    objective    inf_pr   inf_du lg(mu)  ||d||  lg(rg) "
                        "alpha_du alpha_pr   (r: restoration)", ordered=True)
    st = lax.while_loop(lambda s: s.status == R.RUNNING, body, st0)
    # The loop stops in the `body` call whose `top` evaluated the final
    # iterate, so st.y / st.kkt / st.dual_u belong to st.x: no second copy of
    # the derivative code is compiled for the report.
    x = st.x[:n]
    df, Dc = st.df, st.Dc
    mult = R.Multipliers(
        eq=(Dc[:me] * st.y[:me]) / df,
        ineq=st.zl[n:] / df,
        lower=jnp.where(jnp.isfinite(lower), st.zl[:n] / df, 0.0),
        upper=jnp.where(jnp.isfinite(upper), st.zu[:n] / df, 0.0))
    return R.Result(
        x=x, fun=st.f / st.df, converged=st.status == R.CONVERGED, status=st.status,
        iterations=st.it, max_violation=violation(st.x, st.c, Dc), kkt_residual=st.kkt,
        dual_infeasibility=st.dual_u, mu=st.mu, multipliers=mult)
