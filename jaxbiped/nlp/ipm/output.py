"""The iteration table and the `Result` of a solve.

The table resembles IPOPT's (``iter objective inf_pr inf_du lg(mu) ||d||
lg(rg) alpha_du alpha_pr``, plus an ``r`` column flagging restoration); it
is printed from inside the jit by ``jax.debug.print``.  Departures:
``inf_pr`` is the unscaled violation of the original constraints and
bounds; multiplier-estimate iterations print no row.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from .. import _results as R


def print_header():
    jax.debug.print(
        "iter    objective    inf_pr   inf_du lg(mu)  ||d||  lg(rg) "
        "alpha_du alpha_pr   (r: restoration)",
        ordered=True,
    )


def print_row(st, info):
    """One row for the iterate of ``st`` (its last step's sizes)."""
    jax.debug.print(
        "{it:4d} {r:1d} {f: .7e} {pr:.2e} {du:.2e} {lmu:5.1f} {d:.2e} {lrg:5.1f} "
        "{adu:.2e} {apr:.2e}",
        it=st.iteration,
        r=jnp.where(st.in_restoration, 1, 0),
        f=st.f / st.obj_scale,
        pr=info.violation,
        du=info.dual_inf,
        lmu=jnp.log10(st.mu),
        d=st.step_norm,
        lrg=jnp.log10(jnp.maximum(st.delta_w_used, 1e-99)),
        adu=st.alpha_dual,
        apr=st.alpha_primal,
        ordered=True,
    )


def record_row(st, info):
    """``st.history`` with the row of `print_row` written at row
    ``st.iteration`` (dropped past the buffer's end)."""
    h, k = st.history, st.iteration
    row = dict(
        objective=st.f / st.obj_scale,
        inf_pr=info.violation,
        inf_du=info.dual_inf,
        mu=st.mu,
        step_norm=st.step_norm,
        delta_w=st.delta_w_used,
        alpha_primal=st.alpha_primal,
        alpha_dual=st.alpha_dual,
        restoration=st.in_restoration,
        recorded=jnp.asarray(True),
    )
    return R.IterationHistory(
        **{
            name: getattr(h, name).at[k].set(jnp.asarray(v, getattr(h, name).dtype), mode="drop")
            for name, v in row.items()
        }
    )


def to_result(problem, st) -> R.Result:
    """The `Result` of the final state, unscaled.  The
    loop stops in the iteration that evaluated the final iterate, so
    ``st.y``, ``st.kkt_error`` and ``st.dual_inf`` belong to ``st.z``."""
    n, me = problem.n, problem.m_eq
    x = st.z[:n]
    df, Dc = st.obj_scale, st.con_scale
    mult = R.Multipliers(
        eq=(Dc[:me] * st.y[:me]) / df,
        ineq=st.z_lower[n:] / df,
        lower=jnp.where(jnp.isfinite(problem.lower), st.z_lower[:n] / df, 0.0),
        upper=jnp.where(jnp.isfinite(problem.upper), st.z_upper[:n] / df, 0.0),
    )
    return R.Result(
        x=x,
        fun=st.f / st.obj_scale,
        converged=st.status == R.CONVERGED,
        status=st.status,
        iterations=st.iteration,
        max_violation=problem.violation(st.z, st.c, Dc),
        kkt_residual=st.kkt_error,
        dual_infeasibility=st.dual_inf,
        mu=st.mu,
        multipliers=mult,
        history=st.history,
    )
