"""Implicit differentiation of the solution w.r.t. ``args`` and bounds.

At a KKT point the active constraints ``G`` (all equalities; inequalities
and bounds whose multiplier exceeds their slack) satisfy::

    F(x, nu; p) = [grad_x (f + nu . G)(x; p);  G(x; p)] = 0.

The implicit function theorem gives ``d(x, nu) = -M^{-1} dF/dp . dp`` with
``M = dF/d(x, nu)``.  Inactive constraints (multiplier ~0, positive slack)
are *dropped*: their rows are replaced by ``nu_i = 0`` so the shapes stay
static (vmap-friendly).  ``M`` is applied through its pseudo-inverse so that
redundant active constraints (rank-deficient ``dG/dx``) still give the
minimum-norm multiplier sensitivity and the correct ``dx``.

Two ways to solve the sensitivity system (``SolverOptions.implicit_diff``):

- ``"pinv"``: the active-set system above through a dense symmetric
  pseudo-inverse of size ``n + m_eq + m_in + 2n``; exact for redundant
  active constraints; seconds at ~10^3 variables.
- ``"kkt"``: the primal-dual barrier system at the solution, factored by the
  solver's own ``kkt_solver`` (so the structured solver's linear cost
  carries over), as sIPOPT does. Bounds and slacks enter through
  ``Sigma = z / (distance to the bound)``: a slack inequality (multiplier
  ~mu / slack) has a vanishing Sigma and drops out, an active one (distance
  ~mu / multiplier) a huge Sigma that holds it. The ``delta_c``-regularised
  factor preconditions GMRES on the unregularised system, so the answer is
  that of the exact barrier KKT matrix, which differs from the active-set one
  by O(mu). Tangents are NaN if the factorisation fails (no second-order
  sufficient point).
- ``"auto"`` (default): ``"kkt"`` with a structured KKT solver, else ``"pinv"``.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from . import _results as R
from .linalg import gmres


def _parts(spec, x, mult, args, lower, upper):
    """Constraint function G, multipliers nu (G-sign convention), active mask."""
    me, mi = spec.m_eq, spec.m_in
    finL, finU = jnp.isfinite(lower), jnp.isfinite(upper)

    def G(x_, args_, l_, u_):
        parts = list(spec.constraints(x_, *args_))
        parts.append(x_ - jnp.where(finL, l_, 0.0))
        parts.append(jnp.where(finU, u_, 0.0) - x_)
        return jnp.concatenate(parts)

    gval = G(x, args, lower, upper)
    slack = gval[me:]
    lam = jnp.concatenate([mult.ineq, mult.lower, mult.upper])
    fin = jnp.concatenate([jnp.ones(mi, bool), finL, finU])
    # Active iff the multiplier dominates the slack (strict complementarity
    # at an interior-point solution makes the two differ by orders).
    act = fin & (lam > jnp.abs(slack))
    mask = jnp.concatenate([jnp.ones(me, bool), act])
    nu = jnp.concatenate([mult.eq, -lam])
    nu = jnp.where(mask, nu, 0.0)
    return G, nu, mask


def implicit_method(options) -> str:
    """The sensitivity solve `options.implicit_diff` selects ("pinv" or "kkt")."""
    m = options.implicit_diff
    if m == "auto":
        from .structured import StructuredKKTSolver

        return "kkt" if isinstance(options.kkt_solver, StructuredKKTSolver) else "pinv"
    return m


@functools.partial(jax.custom_jvp, nondiff_argnums=(0, 1))
def implicit_layer(spec, options, x, mult, mu, args, lower, upper):
    """Identity on the solution ``(x, mult)`` plus ``fun(x)``; JVP by the IFT.

    `mu`: the solver's final barrier parameter (used by the "kkt" method)."""
    return x, jnp.asarray(spec.fun(x, *args)).reshape(()), mult


@implicit_layer.defjvp
def _implicit_jvp(spec, options, primals, tangents):
    x, mult, mu, args, lower, upper = primals
    _, _, _, dargs, dl, du = tangents
    if implicit_method(options) == "kkt":
        dx, dmult = _kkt_tangent(spec, options, x, mult, mu, args, lower, upper, dargs, dl, du)
    else:
        dx, dmult = _pinv_tangent(spec, x, mult, args, lower, upper, dargs, dl, du)
    f_x = jax.grad(lambda xx: spec.fun(xx, *args))(x)
    _, f_p = jax.jvp(lambda a: jnp.asarray(spec.fun(x, *a)).reshape(()), (args,), (dargs,))
    out = implicit_layer(spec, options, x, mult, mu, args, lower, upper)
    return out, (dx, jnp.dot(f_x, dx) + f_p, dmult)


def _kkt_tangent(spec, options, x, mult, mu, args, lower, upper, dargs, dl, du):
    n, me, mi = spec.n, spec.m_eq, spec.m_in
    D, K = options.derivatives, options.kkt_solver
    dt = x.dtype
    sg = jax.lax.stop_gradient

    def c_raw(z, a):
        e, i = spec.constraints(z[:n], *a)
        return jnp.concatenate([e, i - z[n:]])

    s = spec.constraints(x, *args)[1]
    z = jnp.concatenate([x, s])
    zl = jnp.concatenate([mult.lower, mult.ineq])
    zu = jnp.concatenate([mult.upper, jnp.zeros(mi, dt)])
    xl = jnp.concatenate([lower, jnp.zeros(mi, dt)])
    xu = jnp.concatenate([upper, jnp.full(mi, jnp.inf, dt)])
    hasL, hasU = jnp.isfinite(xl), jnp.isfinite(xu)
    # The distance to a bound at the barrier solution is ~mu / multiplier; use
    # that where rounding (or a fixed variable's relaxation) makes it <= 0.
    tiny = jnp.maximum(mu, 1e-300)
    dL = jnp.where(
        hasL, jnp.maximum(z - jnp.where(hasL, xl, 0.0), tiny / jnp.maximum(zl, 1e-300)), 1.0
    )
    dU = jnp.where(
        hasU, jnp.maximum(jnp.where(hasU, xu, 0.0) - z, tiny / jnp.maximum(zu, 1e-300)), 1.0
    )
    sigL = jnp.where(hasL, zl / dL, 0.0)
    sigU = jnp.where(hasU, zu / dU, 0.0)
    # The solve's gradient-based scaling (here evaluated at the solution), so
    # the regularisation delta_c has the size it has in the solve.
    J0 = D.jacobian(lambda zz: c_raw(zz, args), z)
    g0 = D.gradient(lambda zz: jnp.asarray(spec.fun(zz[:n], *args)).reshape(()), z)
    df = sg(jnp.minimum(1.0, 100.0 / jnp.maximum(jnp.max(jnp.abs(g0)), 1e-300)))
    Dc = sg(jnp.minimum(1.0, 100.0 / jnp.maximum(D.jac_row_max_abs(J0), 1e-300)))
    y = jnp.concatenate([mult.eq, -mult.ineq]) * df / Dc  # scaled, c-sign convention

    def lag(zz, a):
        return df * jnp.asarray(spec.fun(zz[:n], *a)).reshape(()) + jnp.dot(y, Dc * c_raw(zz, a))

    # the rows scaled as in the solve; scaling J0 rather than differentiating
    # Dc * c again saves a compiled copy of the Jacobian (round-off only)
    J = Dc[:, None] * J0
    H = D.hessian(lambda zz: lag(zz, args), z)
    sigma = df * (sigL + sigU)
    dc = options.delta_c_base * jnp.maximum(mu, 1e-300) ** options.kappa_c
    fac, ok = K.factor(H, J, sigma, 0.0, dc)

    # right-hand side: -d/dp (grad_z L, c) plus the moving bounds' Sigma terms
    dlz = jnp.concatenate([jnp.where(jnp.isfinite(lower), dl, 0.0), jnp.zeros(mi, dt)])
    duz = jnp.concatenate([jnp.where(jnp.isfinite(upper), du, 0.0), jnp.zeros(mi, dt)])
    _, gp = jax.jvp(lambda a: jax.grad(lag)(z, a), (args,), (dargs,))
    _, cp = jax.jvp(lambda a: Dc * c_raw(z, a), (args,), (dargs,))
    r_x = -gp + df * (sigL * dlz + sigU * duz)
    r_c = -cp

    N = n + mi

    def matvec(v):  # the unregularised barrier KKT matrix
        vz, vy = v[:N], v[N:]
        hv = D.hess_vec(H, vz)
        return jnp.concatenate([hv + sigma * vz + D.jac_t_vec(J, vy), D.jac_vec(J, vz)])

    def precond(v):
        a, b = K.solve(fac, v[:N], v[N:])
        return jnp.concatenate([a, b])

    def solve(mv, b):
        return gmres(mv, precond, b, options.implicit_gmres_iter)

    # custom_linear_solve makes the tangent transposable (reverse mode): the
    # KKT matrix is symmetric, so the transpose solve is the same solve.
    rhs = jnp.concatenate([r_x, r_c])
    sol = jax.lax.custom_linear_solve(matvec, rhs, solve, symmetric=True)
    sol = jnp.where(ok, sol, jnp.nan)
    dz, dy = sol[:N], sol[N:] * Dc / df
    dzl = jnp.where(hasL, -(sigL * (dz - dlz)), 0.0)
    dzu = jnp.where(hasU, sigU * (dz - duz), 0.0)
    dmult = R.Multipliers(eq=dy[:me], ineq=-dy[me:], lower=dzl[:n], upper=dzu[:n])
    return dz[:n], dmult


def _pinv_tangent(spec, x, mult, args, lower, upper, dargs, dl, du):
    n, me, mi = spec.n, spec.m_eq, spec.m_in
    G, nu, mask = _parts(spec, x, mult, args, lower, upper)

    def F(x_, nu_, args_, l_, u_):
        # Masking nu here makes M = dF/d(x, nu) symmetric (inactive columns
        # vanish), so the cheaper Hermitian (eigh-based) pseudo-inverse applies.
        def lag(xx):
            return spec.fun(xx, *args_) + jnp.dot(jnp.where(mask, nu_, 0.0), G(xx, args_, l_, u_))

        return jnp.concatenate([jax.grad(lag)(x_), jnp.where(mask, G(x_, args_, l_, u_), nu_)])

    M = jax.jacobian(lambda v: F(v[:n], v[n:], args, lower, upper))(jnp.concatenate([x, nu]))
    _, rhs = jax.jvp(lambda a, l_, u_: F(x, nu, a, l_, u_), (args, lower, upper), (dargs, dl, du))
    M = 0.5 * (M + M.T)  # symmetric up to rounding
    d = -jnp.linalg.pinv(M, rtol=1e-12, hermitian=True) @ rhs
    dx, dnu = d[:n], jnp.where(mask, d[n:], 0.0)
    dlam = -dnu[me:]
    dmult = R.Multipliers(
        eq=dnu[:me], ineq=dlam[:mi], lower=dlam[mi : mi + n], upper=dlam[mi + n :]
    )
    return dx, dmult
