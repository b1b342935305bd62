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

Cost: one dense symmetric eigendecomposition of size ``n + m_eq + m_in + 2n``
per JVP; fine for the dense solver's problem sizes, seconds at ~10^3
variables (a structured active-set solve would be the next step).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp

from . import _results as R


def _parts(spec, x, mult, args, lower, upper):
    """Constraint function G, multipliers nu (G-sign convention), active mask."""
    n, me, mi = spec.n, spec.m_eq, spec.m_in
    finL, finU = jnp.isfinite(lower), jnp.isfinite(upper)

    def G(x_, args_, l_, u_):
        parts = []
        if me:
            parts.append(jnp.ravel(spec.eq(x_, *args_)))
        if mi:
            parts.append(jnp.ravel(spec.ineq(x_, *args_)))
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


@functools.partial(jax.custom_jvp, nondiff_argnums=(0,))
def implicit_layer(spec, x, mult, args, lower, upper):
    """Identity on the solution ``(x, mult)`` plus ``fun(x)``; JVP by the IFT."""
    return x, jnp.asarray(spec.fun(x, *args)).reshape(()), mult


@implicit_layer.defjvp
def _implicit_jvp(spec, primals, tangents):
    x, mult, args, lower, upper = primals
    _, _, dargs, dl, du = tangents
    n, me, mi = spec.n, spec.m_eq, spec.m_in
    G, nu, mask = _parts(spec, x, mult, args, lower, upper)

    def F(x_, nu_, args_, l_, u_):
        # Masking nu here makes M = dF/d(x, nu) symmetric (inactive columns
        # vanish), so the cheaper Hermitian (eigh-based) pseudo-inverse applies.
        lag = lambda xx: spec.fun(xx, *args_) + jnp.dot(jnp.where(mask, nu_, 0.0),
                                                        G(xx, args_, l_, u_))
        return jnp.concatenate([jax.grad(lag)(x_), jnp.where(mask, G(x_, args_, l_, u_), nu_)])

    M = jax.jacobian(lambda v: F(v[:n], v[n:], args, lower, upper))(
        jnp.concatenate([x, nu]))
    _, rhs = jax.jvp(lambda a, l_, u_: F(x, nu, a, l_, u_), (args, lower, upper),
                     (dargs, dl, du))
    M = 0.5 * (M + M.T)  # symmetric up to rounding
    d = -jnp.linalg.pinv(M, rtol=1e-12, hermitian=True) @ rhs
    dx, dnu = d[:n], jnp.where(mask, d[n:], 0.0)
    dlam = -dnu[me:]
    dmult = R.Multipliers(eq=dnu[:me], ineq=dlam[:mi], lower=dlam[mi:mi + n],
                          upper=dlam[mi + n:])
    f_x = jax.grad(lambda xx: spec.fun(xx, *args))(x)
    _, f_p = jax.jvp(lambda a: jnp.asarray(spec.fun(x, *a)).reshape(()), (args,), (dargs,))
    out = implicit_layer(spec, x, mult, args, lower, upper)
    return out, (dx, jnp.dot(f_x, dx) + f_p, dmult)
