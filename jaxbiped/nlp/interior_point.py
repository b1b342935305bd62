"""Primal-dual interior-point method (IPOPT-style) as one ``lax.while_loop``.

Internal problem (after adding slacks ``s`` for ``ineq(x) >= 0``)::

    min_z f(z)  s.t.  c(z) = [eq(x); ineq(x) - s] = 0,  zl <= z <= zu,

with ``z = (x, s)``, ``s >= 0``.  Objective and constraint rows are scaled by
IPOPT's gradient-based factors (max gradient 100 at the start point).  Each
iteration: exact Hessian of the Lagrangian, inertia-corrected Newton step on
the barrier problem (``delta_c > 0`` always, see :mod:`.linalg`), fraction to
the boundary, filter line search with one second-order correction, monotone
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
* One second-order correction per iteration; no watchdog; no "acceptable"
  termination level.
* Non-finite trial points are rejected by the line search (backtracking);
  non-finite values at an accepted iterate end the solve as ``nonfinite``.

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

_EPS = jnp.finfo(jnp.float64).eps
# Filter line-search constants (Waechter & Biegler 2006, section 2 and 3).
_GAMMA_TH, _GAMMA_PH, _DELTA, _S_TH, _S_PH = 1e-5, 1e-8, 1.0, 1.1, 2.3
_ETA_PHI, _GAMMA_ALPHA, _KAPPA_RESTO = 1e-8, 0.05, 0.9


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


class _LineSearch(NamedTuple):
    """Carry of the line-search loop (see `normal_step`)."""
    phase: jax.Array  # next trial: 0 full step, 1 second-order correction, 2 backtracking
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
    z0 = jnp.concatenate([x0, spec.constraints(x0, *args)[1]])
    pL = push * jnp.maximum(1.0, jnp.abs(xl))
    pU = push * jnp.maximum(1.0, jnp.abs(xu))
    two = hasL & hasU
    pL = jnp.where(two, jnp.minimum(pL, push * (xu - xl)), pL)
    pU = jnp.where(two, jnp.minimum(pU, push * (xu - xl)), pU)
    z0 = jnp.where(hasL, jnp.maximum(z0, xl + pL), z0)
    z0 = jnp.where(hasU, jnp.minimum(z0, xu - pU), z0)

    # Gradient-based scaling (IPOPT nlp_scaling_method=gradient-based): the
    # objective by df, the constraint rows by Dc, from the derivatives at the
    # start point.  Those are the first iteration's, so the first `top` finds
    # the factors (`scaled_start`) and they live in the state: computing them
    # here would compile one more copy of the Jacobian.
    def scaling(g_raw, J_raw):
        df = jnp.minimum(1.0, 100.0 / jnp.maximum(_amax(g_raw), 1e-300))
        df = jnp.where(jnp.isfinite(df) & opt.obj_scaling, df, 1.0)
        Dc = jnp.minimum(1.0, 100.0 / jnp.maximum(D.jac_row_max_abs(J_raw), 1e-300))
        Dc = jnp.where(jnp.isfinite(Dc) & opt.obj_scaling, Dc, 1.0)
        return df, Dc

    def dists(z):
        return jnp.where(hasL, z - xl, 1.0), jnp.where(hasU, xu - z, 1.0)

    def barrier(f, z, mu):
        dL, dU = dists(z)
        logs = jnp.sum(jnp.where(hasL, jnp.log(dL), 0.0)) + jnp.sum(
            jnp.where(hasU, jnp.log(dU), 0.0))
        return f - mu * logs

    def evaluate(z, st):
        """Scaled f, c at z, sum |c| and finiteness (scaling of state st)."""
        f, c = st.df * f_raw(z), st.Dc * c_raw(z)
        return f, c, jnp.sum(jnp.abs(c)), jnp.isfinite(f) & jnp.all(jnp.isfinite(c))

    def mult_estimate(g, J, zl, zu):
        # Least-squares y: min ||g - zl + zu + J^T y||, via the KKT solver.
        fac, _ = K.factor(None, J, jnp.zeros(N, dt), 1.0, 1e-8)
        _, y = K.solve(fac, -(g - zl + zu), jnp.zeros(m, dt))
        bad = (_amax(y) > 1e3) | ~jnp.all(jnp.isfinite(y))
        return jnp.where(bad, 0.0, y)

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
    # The least-squares estimate is made by the first `top` (reinit_y), from
    # the same g and J: a separate copy here would compile the Jacobian, the
    # factorisation and the solve once more.

    F = opt.max_filter
    mu_floor = min(opt.tol, opt.compl_inf_tol) / 10.0
    i32 = jnp.int32

    def scaled_start(st, g_raw, J_raw):
        """The state of the first iteration, with the scaling applied."""
        df, Dc = scaling(g_raw, J_raw)
        c = Dc * st.c
        th0 = jnp.sum(jnp.abs(c))
        zl, zu, y = st.zl, st.zu, st.y
        if warm:
            floor = opt.warm_start_mult_floor * mu0
            zl = jnp.where(hasL, jnp.maximum(zl * df, floor), 0.0)
            zu = jnp.where(hasU, jnp.maximum(zu * df, floor), 0.0)
            y = y * df / Dc
        return st._replace(f=df * st.f, c=c, zl=zl, zu=zu, y=y, df=df, Dc=Dc,
                           theta_max=1e4 * jnp.maximum(1.0, th0),
                           theta_min=1e-4 * jnp.maximum(1.0, th0))

    def top(st):
        """Derivatives and optimality measures at the current iterate, and the
        state (scaled in the first iteration, where df = 1 and Dc = 1 so far)."""
        x = st.x
        g = D.gradient(lambda z: st.df * f_raw(z), x)
        J = D.jacobian(lambda z: st.Dc * c_raw(z), x)
        first = st.it == 0
        st = jax.tree_util.tree_map(lambda a, b: jnp.where(first, a, b),
                                    scaled_start(st, g, J), st)
        g = jnp.where(first, st.df, 1.0) * g
        J = jnp.where(first, st.Dc, 1.0)[:, None] * J
        df, Dc, y, zl, zu = st.df, st.Dc, st.y, st.zl, st.zu
        y = lax.cond(st.reinit_y, lambda: mult_estimate(g, J, zl, zu), lambda: y)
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
        # 4-7 Hessians of a warm re-solve).  Under vmap both branches run.
        def hessian():
            return D.hessian(lambda z: df * f_raw(z) + jnp.dot(y, Dc * c_raw(z)), x)

        H = lax.cond(conv, lambda: jax.tree_util.tree_map(
            lambda a: jnp.zeros(a.shape, a.dtype), jax.eval_shape(hessian)), hessian)
        finite = (jnp.isfinite(st.f) & jnp.all(jnp.isfinite(st.c)) & jnp.all(jnp.isfinite(g))
                  & jnp.all(jnp.array([jnp.all(jnp.isfinite(a)) for a in
                                       jax.tree_util.tree_leaves((J, H))] + [True])))
        return st, dict(g=g, J=J, H=H, y=y, JTy=JTy, finite=finite, E=E, E0=E(0.0),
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

    def direction(st, T, mu):
        """The Newton step of the barrier problem or, in restoration, the
        Levenberg-Marquardt step on 0.5||c||^2 + mu_r * log-barrier.

        Both are solves with the same KKT solver (restoration: H = 0,
        delta_c = 1, delta_w = lam), so one factorisation site and one solve
        serve both modes: a copy of each per mode would be compiled otherwise.
        """
        rs = st.resto
        J, dL, dU = T["J"], T["dL"], T["dU"]
        sigL = jnp.where(hasL, st.zl / dL, 0.0)
        sigU = jnp.where(hasU, st.zu / dU, 0.0)
        gphi = T["g"] - jnp.where(hasL, mu / dL, 0.0) + jnp.where(hasU, mu / dU, 0.0)
        mu_r = st.mu_r
        sig_r = mu_r * (jnp.where(hasL, 1.0 / dL**2, 0.0) + jnp.where(hasU, 1.0 / dU**2, 0.0))
        gb = -jnp.where(hasL, mu_r / dL, 0.0) + jnp.where(hasU, mu_r / dU, 0.0)
        lam = 1e-10 + 1e-3 * jnp.minimum(1.0, jnp.sqrt(jnp.sum(st.c**2)))
        H = jax.tree_util.tree_map(lambda a: jnp.where(rs, jnp.zeros_like(a), a), T["H"])
        sigma = jnp.where(rs, sig_r, sigL + sigU)
        dc = jnp.where(rs, 1.0, opt.delta_c_base * mu ** opt.kappa_c)
        r_x = jnp.where(rs, -gb, -(gphi + T["JTy"]))

        # Inertia correction (Waechter & Biegler 2006, Algorithm IC): try
        # delta_w = 0 first (restoration: lam), then grow it.  One
        # factorisation inside the loop, so it is compiled once.
        def ic_body(carry):
            dw, _, _, k = carry
            first = jnp.where(st.dw_last == 0, opt.delta_w_0,
                              jnp.maximum(opt.delta_w_min, st.dw_last / 3.0))
            grow = jnp.where(st.dw_last == 0, 100.0, 8.0) * dw
            dw = jnp.where(k == 0, jnp.where(rs, lam, 0.0), jnp.where(k == 1, first, grow))
            fac, ok = K.factor(H, J, sigma, dw, dc)
            return dw, fac, ok, k + 1

        fac_shape = jax.eval_shape(lambda: K.factor(H, J, sigma, 0.0, dc))
        fac_init = jax.tree_util.tree_map(lambda a: jnp.zeros(a.shape, a.dtype), fac_shape)
        dw, fac, ok, _ = lax.while_loop(
            lambda c: (c[3] == 0) | ((~c[2]) & (c[0] <= opt.delta_w_max)), ic_body,
            (jnp.asarray(0.0, dt),) + fac_init + (jnp.asarray(0, i32),))
        dx, dy = K.solve(fac, r_x, -st.c)
        return dict(dx=dx, dy=dy, fac=fac, dw=dw, ok=ok, sigL=sigL, sigU=sigU, gphi=gphi,
                    r_x=r_x, gb=gb)

    def normal_step(st, T, mu, lin):
        x, y, zl, zu = st.x, st.y, st.zl, st.zu
        dL, dU = T["dL"], T["dU"]
        dx, dy, fac, dw, ok = lin["dx"], lin["dy"], lin["fac"], lin["dw"], lin["ok"]
        sigL, sigU, gphi, r_x = lin["sigL"], lin["sigU"], lin["gphi"], lin["r_x"]

        tau = jnp.maximum(opt.tau_min, 1.0 - mu)
        theta = jnp.sum(jnp.abs(st.c))
        phi = barrier(st.f, x, mu)
        gd = jnp.dot(gphi, dx)
        amax = ftb(dx, dL, dU, tau)
        ngd = jnp.maximum(-gd, 1e-300)
        amin = jnp.where(
            gd < 0,
            _GAMMA_ALPHA * jnp.where(
                theta <= st.theta_min,
                jnp.minimum(jnp.minimum(_GAMMA_TH, _GAMMA_PH * theta / ngd),
                            _DELTA * theta ** _S_TH / ngd ** _S_PH),
                jnp.minimum(_GAMMA_TH, _GAMMA_PH * theta / ngd)),
            _GAMMA_ALPHA * _GAMMA_TH)
        amin = jnp.maximum(amin, 1e-14)
        tiny = _amax(dx / (1.0 + jnp.abs(x))) < 10 * _EPS

        def accept(th_t, ph_t, fin_t, a):
            switching = (gd < 0) & (a * ngd ** _S_PH > _DELTA * theta ** _S_TH)
            armijo = ph_t <= phi + _ETA_PHI * a * gd
            f_type = switching & (theta <= st.theta_min)
            suff = (th_t <= (1 - _GAMMA_TH) * theta) | (ph_t <= phi - _GAMMA_PH * theta)
            ok_ = jnp.where(f_type, armijo, suff)
            ok_ = ok_ & ~in_filter(st, th_t, ph_t) & (th_t <= st.theta_max) & fin_t
            return ok_, f_type & armijo

        def trial(a, d):
            zt = x + a * d
            ft, ct, tht, fint = evaluate(zt, st)
            pht = barrier(ft, zt, mu)
            fint = fint & jnp.isfinite(pht)
            return zt, ft, ct, tht, pht, fint

        # Line search as one loop of trial points, so that the functions are
        # compiled once, not once per kind of trial: phase 0 the full step,
        # phase 1 one second-order correction (when the full step increased
        # theta), phase 2 backtracking along dx from amax.
        def ls_more(c):
            return ~(c.acc1 | c.ok_s | c.acc) & (
                (c.phase < 2) | ((0.5 * c.a >= amin) & (c.kbt < 60)))

        def ls_body(c):
            ph = c.phase

            def soc_dir():
                dxs_, dys_ = K.solve(fac, r_x, -(amax * st.c + c.cb))
                return dxs_, dys_, ftb(dxs_, dL, dU, tau)

            dxs, dys, a_s = lax.cond(ph == 1, soc_dir, lambda: (c.dxs, c.dys, c.a_s))
            a_t = jnp.where(ph == 0, amax, jnp.where(ph == 1, a_s, 0.5 * c.a))
            zt, ft, ct, tht, pht, fint = trial(a_t, jnp.where(ph == 1, dxs, dx))
            acc_t, fty_t = accept(tht, pht, fint, jnp.where(ph == 2, a_t, amax))
            # the corrected trial leaves the backtracking state alone
            full, soc, bt = ph == 0, ph == 1, ph == 2
            acc1 = jnp.where(full, acc_t | (tiny & fint), c.acc1)
            need_soc = (~acc1) & fint & (tht >= theta) & (m > 0)
            return _LineSearch(
                phase=jnp.where(full & need_soc, 1, 2).astype(i32),
                a=jnp.where(bt, a_t, c.a), acc1=acc1,
                ok_s=jnp.where(soc, acc_t, c.ok_s), acc=jnp.where(bt, acc_t, c.acc),
                fty=jnp.where(soc, c.fty, fty_t),
                zb=jnp.where(soc, c.zb, zt), fb=jnp.where(soc, c.fb, ft),
                cb=jnp.where(soc, c.cb, ct), finb=jnp.where(soc, c.finb, fint),
                kbt=c.kbt + jnp.where(bt, 1, 0),
                fts=jnp.where(soc, fty_t, c.fts), zs=jnp.where(soc, zt, c.zs),
                fs=jnp.where(soc, ft, c.fs), cs=jnp.where(soc, ct, c.cs),
                dxs=dxs, dys=dys, a_s=a_s)

        false = jnp.asarray(False)
        ls = lax.while_loop(ls_more, ls_body, _LineSearch(
            phase=jnp.asarray(0, i32), a=amax, acc1=false, ok_s=false, acc=false,
            fty=false, zb=x, fb=st.f, cb=st.c, finb=jnp.asarray(True),
            kbt=jnp.asarray(0, i32), fts=false, zs=x, fs=st.f, cs=st.c,
            dxs=jnp.zeros_like(dx), dys=jnp.zeros_like(dy), a_s=amax))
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
            resto=jnp.asarray(True), resto_th0=theta, mu_r=mu, stall=jnp.asarray(0, i32),
            resto_it=jnp.asarray(0, i32), alpha_pr=a_bt, alpha_du=jnp.asarray(0.0, dt),
            dnorm=_amax(dx), dw_used=dw)
        bad = bad._replace(status=jnp.where(finb, bad.status, R.NONFINITE))
        out = jax.tree_util.tree_map(lambda a_, b_: jnp.where(acc, a_, b_), good, bad)
        out = out._replace(dw_last=jnp.where(dw > 0, dw, st.dw_last))
        return out._replace(status=jnp.where(ok, out.status, R.LINEAR_SOLVER_FAILED))

    def resto_step(st, T, mu, lin):
        """One Levenberg-Marquardt step on 0.5||c||^2 + mu_r * log-barrier."""
        x, J, dL, dU = st.x, T["J"], T["dL"], T["dU"]
        mu_r = st.mu_r
        dx, gb, lam = lin["dx"], lin["gb"], lin["dw"]
        tau = jnp.maximum(opt.tau_min, 1.0 - mu_r)
        amax = ftb(dx, dL, dU, tau)

        def psi(z, c):
            dL_, dU_ = dists(z)
            return 0.5 * jnp.sum(c**2) - mu_r * (jnp.sum(jnp.where(hasL, jnp.log(dL_), 0.0))
                                                 + jnp.sum(jnp.where(hasU, jnp.log(dU_), 0.0)))

        psi0 = psi(x, st.c)
        slope = jnp.dot(D.jac_t_vec(J, st.c) + gb, dx)

        def bt_body(c):
            a, _, _, _, _, k = c
            a = jnp.where(k == 0, a, 0.5 * a)
            zt = x + a * dx
            ft, ct, _, fint = evaluate(zt, st)
            pt = psi(zt, ct)
            ok_ = fint & jnp.isfinite(pt) & (pt <= psi0 + 1e-4 * a * jnp.minimum(slope, 0.0))
            return a, ok_, zt, ft, ct, k + 1

        a, ok_, zt, ft, ct, _ = lax.while_loop(
            lambda c: (~c[1]) & (c[5] < 50), bt_body,
            (amax, jnp.asarray(False), x, st.f, st.c, jnp.asarray(0, i32)))
        zt = jnp.where(ok_, zt, x)
        ft = jnp.where(ok_, ft, st.f)
        ct = jnp.where(ok_, ct, st.c)
        theta, th_new = jnp.sum(jnp.abs(st.c)), jnp.sum(jnp.abs(ct))
        stalled = th_new >= (1.0 - 1e-6) * theta
        stall = jnp.where(stalled, st.stall + 1, 0)
        mu_r_new = jnp.maximum(0.1 * mu_r, 1e-12)
        exit_ = (th_new <= _KAPPA_RESTO * st.resto_th0) & ~in_filter(
            st, th_new, barrier(ft, zt, mu))
        # A stall at a nearly feasible point (violation ~1e-7, seen on the gait
        # problem) is a failure of the method, not evidence of infeasibility.
        infeas = ((stall >= 5) & (mu_r <= 1e-11) & (violation(zt, ct, st.Dc) > 1e3 * opt.feas_tol)
                  & ~exit_)
        status = jnp.where(infeas, R.INFEASIBLE, st.status)
        status = jnp.where((st.resto_it + 1 >= opt.max_resto_iter) & ~exit_ & ~infeas,
                           R.RESTORATION_FAILED, status)
        # Already feasible, yet neither the filter nor the restoration line
        # search accepts any step: nothing left to try.
        stuck = (~ok_) & (_amax(st.c) <= 0.1 * opt.feas_tol) & ~exit_
        status = jnp.where(stuck, R.LINE_SEARCH_FAILED, status)
        dLn, dUn = dists(zt)
        zl = jnp.where(exit_, jnp.where(hasL, mu / dLn, 0.0), st.zl)
        zu = jnp.where(exit_, jnp.where(hasU, mu / dUn, 0.0), st.zu)
        return st._replace(x=zt, f=ft, c=ct, zl=zl, zu=zu, mu_r=mu_r_new, stall=stall,
                           resto_it=st.resto_it + 1, resto=~exit_, reinit_y=exit_,
                           status=status, alpha_pr=a, alpha_du=jnp.asarray(0.0, dt),
                           dnorm=_amax(dx), dw_used=lam)

    def body(st):
        st, T = top(st)
        st = st._replace(y=T["y"], reinit_y=jnp.asarray(False), kkt=T["E0"],
                         dual_u=T["dual_u"])
        if opt.verbose:
            jax.debug.print(
                "{it:4d} {r:1d} {f: .7e} {pr:.2e} {du:.2e} {lmu:5.1f} {d:.2e} {lrg:5.1f} "
                "{adu:.2e} {apr:.2e}", it=st.it, r=jnp.where(st.resto, 1, 0),
                f=st.f / st.df, pr=T["viol"], du=T["dual_u"], lmu=jnp.log10(st.mu),
                d=st.dnorm, lrg=jnp.log10(jnp.maximum(st.dw_used, 1e-99)),
                adu=st.alpha_du, apr=st.alpha_pr, ordered=True)
        # Monotone barrier update, possibly several decreases at once.
        def mu_body(c):
            mu_, k = c
            return jnp.maximum(mu_floor, jnp.minimum(opt.kappa_mu * mu_, mu_**opt.theta_mu)), k + 1

        mu_new, _ = lax.while_loop(
            lambda c: (c[1] < 8) & (T["E"](c[0]) <= opt.kappa_eps * c[0]) & (c[0] > mu_floor),
            mu_body, (st.mu, jnp.asarray(0, i32)))
        mu_new = jnp.where(st.resto, st.mu, mu_new)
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
        lin = direction(st, Ta, mu_new)
        new = lax.cond(st.resto, resto_step, normal_step, st, Ta, mu_new, lin)
        new = new._replace(it=st.it + 1)
        done = stop != R.RUNNING
        out = jax.tree_util.tree_map(lambda a_, b_: jnp.where(done, a_, b_), st, new)
        return out._replace(status=jnp.where(done, stop, out.status))

    st0 = _State(
        x=z0, y=y0, zl=zl0, zu=zu0, f=f_raw(z0), c=c_raw(z0), mu=mu0,
        df=jnp.asarray(1.0, dt), Dc=jnp.ones(m, dt), theta_max=jnp.asarray(jnp.inf, dt),
        theta_min=jnp.asarray(0.0, dt),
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
        x=x, fun=f_raw(st.x), converged=st.status == R.CONVERGED, status=st.status,
        iterations=st.it, max_violation=violation(st.x, st.c, Dc), kkt_residual=st.kkt,
        dual_infeasibility=st.dual_u, mu=st.mu, multipliers=mult)
