"""The problem the interior-point loop solves, built from the user's.

With one slack ``s_i >= 0`` per inequality ``ineq_i(x) >= 0`` the loop
works on ``z = (x, s)`` (``N = n + m_in`` entries)::

    min_z f(x)  s.t.  c(z) = [eq(x); ineq(x) - s] = 0,  zl <= z <= zu,

``zl = (lower, 0)``, ``zu = (upper, inf)``.  Fixed variables (``lower ==
upper``) get a relaxation of ``0.1 feas_tol`` on both sides so that the
barrier is defined: IPOPT's ``bound_relax_factor`` relaxes every bound, here
only the fixed ones are, so the others hold exactly.  The scaling of ``f``
and ``c`` (`initialisation`) lives in the state, not here.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

DTYPE = jnp.float64


def amax(v):
    """``max |v_i|`` (0 for an empty ``v``)."""
    return jnp.max(jnp.abs(v), initial=0.0)


class Problem(eqx.Module):
    """The slack formulation of a solve's problem, with its bounds.

    Attributes:
      spec: the static problem description (``fun``, ``constraints``,
        sizes).
      args: extra arguments of the user's functions.
      lower, upper: the user's bounds on ``x``, shape ``(n,)``.
      zl, zu: bounds of ``z``, shape ``(N,)``, fixed variables relaxed.
      has_lower, has_upper: which entries of ``zl`` / ``zu`` are finite.
      n_bounds: number of finite bounds, at least 1 (averages in the
        scaled optimality error).
    """

    spec: object = eqx.field(static=True)
    args: tuple
    lower: jax.Array
    upper: jax.Array
    zl: jax.Array
    zu: jax.Array
    has_lower: jax.Array
    has_upper: jax.Array
    n_bounds: jax.Array

    @property
    def n(self) -> int:
        """Number of user variables."""
        return self.spec.n

    @property
    def m_eq(self) -> int:
        return self.spec.m_eq

    @property
    def m_in(self) -> int:
        return self.spec.m_in

    @property
    def size(self) -> int:
        """``N = n + m_in``, the length of ``z``."""
        return self.spec.n + self.spec.m_in

    @property
    def m(self) -> int:
        """Number of constraint rows of ``c``."""
        return self.spec.m_eq + self.spec.m_in

    def objective(self, z):
        """Unscaled ``f(x)`` as a float64 scalar."""
        return jnp.asarray(self.spec.fun(z[: self.n], *self.args), DTYPE).reshape(())

    def constraints(self, z):
        """Unscaled ``c(z) = [eq(x); ineq(x) - s]``, shape ``(m,)``."""
        e, i = self.spec.constraints(z[: self.n], *self.args)
        return jnp.concatenate([e, i - z[self.n :]])

    def distances(self, z):
        """``(z - zl, zu - z)``, 1 where the bound is infinite."""
        return (
            jnp.where(self.has_lower, z - self.zl, 1.0),
            jnp.where(self.has_upper, self.zu - z, 1.0),
        )

    def log_sum(self, z):
        """Sum of the logarithms of the finite bounds' distances."""
        dL, dU = self.distances(z)
        return jnp.sum(jnp.where(self.has_lower, jnp.log(dL), 0.0)) + jnp.sum(
            jnp.where(self.has_upper, jnp.log(dU), 0.0)
        )

    def barrier(self, f, z, mu):
        """Barrier objective ``phi = f - mu * log_sum(z)``."""
        return f - mu * self.log_sum(z)

    def evaluate(self, z, obj_scale, con_scale):
        """Scaled ``f`` and ``c`` at ``z``, ``theta = sum |c|`` and whether
        both are finite."""
        f, c = obj_scale * self.objective(z), con_scale * self.constraints(z)
        return f, c, jnp.sum(jnp.abs(c)), jnp.isfinite(f) & jnp.all(jnp.isfinite(c))

    def violation(self, z, c, con_scale):
        """Largest violation of the original constraints and bounds at ``z``
        (absolute, unscaled), from the scaled constraint values ``c``."""
        n, me = self.n, self.m_eq
        craw = c / con_scale
        vin = jnp.maximum(0.0, -(craw[me:] + z[n:]))
        xx = z[:n]
        vb = jnp.maximum(jnp.maximum(0.0, self.lower - xx), jnp.maximum(0.0, xx - self.upper))
        return jnp.maximum(jnp.maximum(amax(craw[:me]), amax(vin)), amax(vb))


def make_problem(spec, args, lower, upper, feas_tol) -> Problem:
    """`Problem` of ``spec`` with the bounds of ``z`` (fixed variables
    relaxed by ``0.1 * feas_tol``, below the tolerance, so that the reported
    bound violation of a fixed variable never blocks convergence)."""
    mi = spec.m_in
    xl = jnp.concatenate([lower, jnp.zeros(mi, DTYPE)])
    xu = jnp.concatenate([upper, jnp.full(mi, jnp.inf, DTYPE)])
    fixed = (
        jnp.isfinite(xl) & jnp.isfinite(xu) & ((xu - xl) <= 1e-12 * jnp.maximum(1.0, jnp.abs(xl)))
    )
    relax = jnp.where(fixed, 0.1 * feas_tol, 0.0)
    xl = jnp.where(fixed, xl - relax, xl)
    xu = jnp.where(fixed, xu + relax, xu)
    hasL, hasU = jnp.isfinite(xl), jnp.isfinite(xu)
    nb = jnp.maximum(1, jnp.sum(hasL) + jnp.sum(hasU))
    return Problem(
        spec=spec,
        args=args,
        lower=lower,
        upper=upper,
        zl=xl,
        zu=xu,
        has_lower=hasL,
        has_upper=hasU,
        n_bounds=nb,
    )
