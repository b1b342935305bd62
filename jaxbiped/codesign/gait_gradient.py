"""lambda and the simulated COT as differentiable functions of the gait itself.

`lambda_and_gradient(params, t, q, dq, u, wn)` returns the spectral radius
lambda of the closed-loop (PFL) Poincare map at its fixed point and the
simulated COT of that step, with their gradients with respect to every knot
value of the reference (q_k, dq_k (N+1, 5), u_k (N, 4)) and the gain wn: one
gradient of about 850 entries at N = 60, by reverse mode.

**How the gradient is formed** (theta = (q, dq, u, wn); P(x, theta) the step
map, J = dP/dx at the fixed point x*, l the dominant eigenvalue with right and
left eigenvectors r, v): the same first-order quantities as
`closed_loop_metrics`, contracted in reverse instead of pushed forward.

- x*(theta) by the implicit function theorem: dx*/dtheta = (I - J)^-1 P_theta;
- d|l| = Re(conj(l) / |l| * v^T dJ r / (v^T r)) (a simple eigenvalue's
  perturbation), so with s(x, theta) = Re(c v^T J(x, theta) r),
  c = conj(l) / (|l| v^T r) held constant,
  dlambda/dtheta = s_theta + w^T P_theta with (I - J)^T w = s_x;
- dCOT/dtheta = cot_theta + w_c^T P_theta with (I - J)^T w_c = cot_x.

s is a mixed second derivative of the step: one reverse pass over the
forward-mode product J r (diffrax `DirectAdjoint`, which supports both
modes; one tangent for a real eigenvalue, two for a complex pair). The
P_theta and cot_theta terms are one reverse pass of the step (recursive
checkpointing) with two cotangents. Before both, the fixed point is solved
by Newton and J formed by forward mode (10 tangents), as for lambda alone.

Valid where the dominant eigenvalue is simple (see `closed_loop_metrics`:
trust the gradient where `gap` is not small) and the fixed point converged.
The COT gradient has the few-per-cent bias of `closed_loop_metrics`' (the
kinks of |u dq| under steps sized by the state error alone).
"""

from __future__ import annotations

import dataclasses
import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..control import PFL, Reference
from ..control.reference import HOLDS, INTERPOLATIONS
from ..model import BipedParams
from ..poincare import dominant_eigen, newton_fixed_point
from ..simulate import SimOptions, simulate_step, walk

__all__ = ["GaitGradient", "gait_lambda", "lambda_and_gradient"]


class GaitGradient(eqx.Module):
    """lambda and the simulated COT at the fixed point, with their gradients in the gait.

    Attributes:
        lam: spectral radius of dP/dx at x*.
        cot_sim: simulated COT of the step from x*.
        dlam_dq, dlam_ddq: (N+1, 5) per rad and per rad/s of the reference's knots.
        dlam_du: (N, 4) per N m of the feed-forward torques.
        dlam_dwn: () per rad/s of the PFL gain.
        dcot_dq, dcot_ddq, dcot_du, dcot_dwn: the same for `cot_sim`.
        fixed_point: x* (10,).
        eigenvalues: (10,) complex, by decreasing modulus.
        gap: relative modulus gap of the dominant eigenvalue (pair).
        residual: |P(x*) - x*|_inf.
        converged: Newton converged, residual small, no fall, a forward step,
            and the gradient's own simulations ended in a touchdown.
    """

    lam: jax.Array
    cot_sim: jax.Array
    dlam_dq: jax.Array
    dlam_ddq: jax.Array
    dlam_du: jax.Array
    dlam_dwn: jax.Array
    dcot_dq: jax.Array
    dcot_ddq: jax.Array
    dcot_du: jax.Array
    dcot_dwn: jax.Array
    fixed_point: jax.Array
    eigenvalues: jax.Array
    gap: jax.Array
    residual: jax.Array
    converged: jax.Array


def _check(params, t, q, dq, u, wn, zeta, x_guess, hold, interpolation):
    """Concrete, validated numpy inputs; ValueError naming the field otherwise."""
    if not isinstance(params, BipedParams):
        raise ValueError(f"params must be a BipedParams, got {type(params).__name__}")
    if hold not in HOLDS:
        raise ValueError(f"hold must be one of {HOLDS}, got {hold!r}")
    if interpolation not in INTERPOLATIONS:
        raise ValueError(f"interpolation must be one of {INTERPOLATIONS}, got {interpolation!r}")
    t = np.asarray(t, float)
    if t.ndim != 1 or t.shape[0] < 3:
        raise ValueError(f"t must have shape (N+1,) with N >= 2, got {t.shape}")
    n = t.shape[0] - 1
    arrays = {"t": t}
    for name, a, shape in (
        ("q", q, (n + 1, 5)),
        ("dq", dq, (n + 1, 5)),
        ("u", u, (n, 4)),
        ("wn", wn, ()),
        ("zeta", zeta, ()),
    ):
        a = np.asarray(a, float)
        if a.shape != shape:
            raise ValueError(f"{name} must have shape {shape} for {n + 1} knots, got {a.shape}")
        arrays[name] = a
    if x_guess is not None:
        x = np.asarray(x_guess, float)
        if x.shape != (10,):
            raise ValueError(f"x_guess must have shape (10,), got {x.shape}")
        arrays["x_guess"] = x
    for name, a in arrays.items():
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} must be finite")
    if not np.all(np.diff(t) > 0):
        raise ValueError("t must be strictly increasing")
    for name in ("wn", "zeta"):
        if not arrays[name] > 0:
            raise ValueError(f"{name} must be > 0, got {float(arrays[name])}")
    if x_guess is None:
        arrays["x_guess"] = np.concatenate([arrays["q"][0], arrays["dq"][0]])
    return arrays


def _step(params, t, theta, x, zeta, hold, interpolation, options):
    q, dq, u, wn = theta
    ref = Reference(t=t, q=q, dq=dq, u=u, hold=hold, interpolation=interpolation)
    return simulate_step(params, PFL(ref, wn, zeta), x, t, options=options)


_STATIC = ("hold", "interpolation", "warmup_steps", "tol", "max_steps", "options")


@functools.partial(jax.jit, static_argnames=_STATIC)
def _fixed_point(
    params, t, theta, x0, zeta, *, hold, interpolation, warmup_steps, tol, max_steps, options
):
    """x*, J = dP/dx (10, 10) and cot_x (10,) at x* (forward mode), the COT,
    the residual |P(x*) - x*|_inf and whether x* is a walking fixed point."""
    fwd = dataclasses.replace(options, adjoint="forward")

    def step(x, _):
        s = _step(params, t, theta, x, zeta, hold, interpolation, fwd)
        return (s.x_plus, s.cot), s

    if warmup_steps > 0:
        ref = Reference(
            t=t, q=theta[0], dq=theta[1], u=theta[2], hold=hold, interpolation=interpolation
        )
        x0 = walk(params, PFL(ref, theta[3], zeta), x0, t, warmup_steps, options=fwd).x_plus[-1]

    # the last iterate's J is the one the gradient needs, and comes with the
    # solve: a warm start at a fixed point costs one pass (P and its 10 tangents)
    newton = newton_fixed_point(step, x0, tol=tol, max_steps=max_steps)
    xs, s, (J, cot_x) = newton.x, newton.aux, newton.jacobian
    residual = jnp.max(jnp.abs(s.x_plus - xs))
    ok = (residual <= tol) & ~s.fell & (s.step_length > 0)
    return xs, J, cot_x, s.cot, residual, ok


def _real_phase(z):
    """z times the unit complex number that makes its largest-modulus entry real positive."""
    k = jnp.argmax(jnp.abs(z))
    return z * jnp.conj(z[k]) / jnp.abs(z[k])


@jax.jit
def _eigen(J):
    lam1, r, v, gap, eigenvalues = dominant_eigen(J)
    is_pair = jnp.abs(jnp.imag(lam1)) > 1e-10 * jnp.abs(lam1)
    return lam1, _real_phase(r), _real_phase(v), gap, eigenvalues, is_pair


_PASS_STATIC = ("hold", "interpolation", "options", "direct_max_steps", "pair")


@functools.partial(jax.jit, static_argnames=_PASS_STATIC)
def _passes(
    params,
    t,
    theta,
    xs,
    J,
    cot_x,
    zeta,
    lam1,
    r,
    v,
    *,
    hold,
    interpolation,
    options,
    direct_max_steps,
    pair,
):
    """Gradients (theta-shaped) of lambda and the COT, and whether every pass touched down."""
    lam = jnp.abs(lam1)
    alpha = (jnp.conj(lam1) / (lam * jnp.dot(v, r))) * v  # s = Re(alpha^T J r)
    # a real eigenvalue has real eigenvectors (after `_real_phase`): one tangent
    tangents = jnp.stack([jnp.real(r), jnp.imag(r)]) if pair else jnp.real(r)[None]
    weights = jnp.stack([jnp.real(alpha), -jnp.imag(alpha)]) if pair else jnp.real(alpha)[None]
    direct = dataclasses.replace(options, adjoint="direct", max_steps=direct_max_steps)
    reverse = dataclasses.replace(options, adjoint="reverse")

    def s_fn(x, th):
        def P(y):
            s = _step(params, t, th, y, zeta, hold, interpolation, direct)
            return s.x_plus, s.fell

        def jr(tan):
            _, out, fell = jax.jvp(P, (x,), (tan,), has_aux=True)
            return out, fell

        JR, fell = jax.vmap(jr)(tangents)
        return jnp.sum(weights * JR), jnp.any(fell)

    (s_x, s_th), fell_direct = jax.grad(s_fn, argnums=(0, 1), has_aux=True)(xs, theta)
    A = jnp.eye(10) - J
    w = jnp.linalg.solve(A.T, jnp.stack([s_x, cot_x], axis=1)).T  # (2, 10)

    def step(th):
        s = _step(params, t, th, xs, zeta, hold, interpolation, reverse)
        return (s.x_plus, s.cot), s.fell

    _, vjp, fell_rev = jax.vjp(step, theta, has_aux=True)
    (g,) = jax.vmap(vjp)((w, jnp.array([0.0, 1.0])))
    g_lam = jax.tree_util.tree_map(lambda a, b: a + b[0], s_th, g)
    g_cot = jax.tree_util.tree_map(lambda b: b[1], g)
    return g_lam, g_cot, ~fell_direct & ~fell_rev


def _solve(
    params, t, theta, x0, zeta, *, hold, interpolation, warmup_steps, tol, max_steps, options
):
    xs, J, cot_x, cot, residual, ok = _fixed_point(
        params,
        t,
        theta,
        x0,
        zeta,
        hold=hold,
        interpolation=interpolation,
        warmup_steps=warmup_steps,
        tol=tol,
        max_steps=max_steps,
        options=options,
    )
    return xs, J, cot_x, cot, residual, ok, _eigen(J)


def _inputs(params, t, q, dq, u, wn, zeta, x_guess, hold, interpolation):
    a = _check(params, t, q, dq, u, wn, zeta, x_guess, hold, interpolation)
    theta = tuple(jnp.asarray(a[k]) for k in ("q", "dq", "u", "wn"))
    return jnp.asarray(a["t"]), theta, jnp.asarray(a["x_guess"]), jnp.asarray(a["zeta"])


def gait_lambda(
    params,
    t,
    q,
    dq,
    u,
    wn,
    *,
    zeta=1.0,
    x_guess=None,
    hold: str = "still",
    interpolation: str = "linear",
    warmup_steps: int = 0,
    tol: float = 1e-10,
    max_steps: int = 30,
    options: SimOptions = SimOptions(),
):
    """`(lam, cot_sim, converged, fixed_point)` of the PFL closed loop on a gait,
    without derivatives (the values `lambda_and_gradient` differentiates; same arguments)."""
    t, theta, x0, zeta = _inputs(params, t, q, dq, u, wn, zeta, x_guess, hold, interpolation)
    xs, _, _, cot, _, ok, (lam1, *_) = _solve(
        params,
        t,
        theta,
        x0,
        zeta,
        hold=hold,
        interpolation=interpolation,
        warmup_steps=warmup_steps,
        tol=tol,
        max_steps=max_steps,
        options=options,
    )
    return jnp.abs(lam1), cot, ok, xs


def lambda_and_gradient(
    params,
    t,
    q,
    dq,
    u,
    wn,
    *,
    zeta=1.0,
    x_guess=None,
    hold: str = "still",
    interpolation: str = "linear",
    warmup_steps: int = 0,
    tol: float = 1e-10,
    max_steps: int = 30,
    options: SimOptions = SimOptions(),
    direct_max_steps: int = 256,
) -> GaitGradient:
    """lambda and the simulated COT of the PFL closed loop on a gait, with their
    gradients in every knot value of the reference and in wn (module docstring).

    Args:
        params: the biped (`BipedParams`).
        t: (N+1,) s, the knot times (held fixed: no gradient).
        q, dq: (N+1, 5) rad, rad/s; u: (N, 4) N m (zero-order hold): the reference.
        wn: rad/s, the PFL gain (> 0); zeta: its damping (> 0, held fixed).
        x_guess: (10,) start of the Newton solve (default: the gait's first
            state; a previous call's `fixed_point` converges faster).
        hold, interpolation: the `Reference`'s options.
        warmup_steps, tol, max_steps: as in `closed_loop_metrics`.
        options: simulator options (`SimOptions`; the adjoint is chosen here).
        direct_max_steps: integrator step limit per knot interval of the mixed
            pass (`DirectAdjoint`'s cost grows with it; a segment that needs
            more steps makes `converged` False).

    Returns:
        `GaitGradient`. Raises `ValueError` naming the field for bad input.
    """
    t, theta, x0, zeta = _inputs(params, t, q, dq, u, wn, zeta, x_guess, hold, interpolation)
    if not (isinstance(direct_max_steps, int) and direct_max_steps >= 1):
        raise ValueError(f"direct_max_steps must be a positive int, got {direct_max_steps!r}")
    xs, J, cot_x, cot, residual, ok, (lam1, r, v, gap, eigenvalues, is_pair) = _solve(
        params,
        t,
        theta,
        x0,
        zeta,
        hold=hold,
        interpolation=interpolation,
        warmup_steps=warmup_steps,
        tol=tol,
        max_steps=max_steps,
        options=options,
    )
    g_lam, g_cot, ok_passes = _passes(
        params,
        t,
        theta,
        xs,
        J,
        cot_x,
        zeta,
        lam1,
        r,
        v,
        hold=hold,
        interpolation=interpolation,
        options=options,
        direct_max_steps=direct_max_steps,
        pair=bool(is_pair),
    )
    return GaitGradient(
        lam=jnp.abs(lam1),
        cot_sim=cot,
        dlam_dq=g_lam[0],
        dlam_ddq=g_lam[1],
        dlam_du=g_lam[2],
        dlam_dwn=g_lam[3],
        dcot_dq=g_cot[0],
        dcot_ddq=g_cot[1],
        dcot_du=g_cot[2],
        dcot_dwn=g_cot[3],
        fixed_point=xs,
        eigenvalues=eigenvalues,
        gap=gap,
        residual=residual,
        converged=ok & ok_passes,
    )
