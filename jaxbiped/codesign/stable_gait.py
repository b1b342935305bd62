"""Stability-constrained gait optimization: minimise COT subject to the gait
NLP and lambda(gait, wn) <= lambda_max.

lambda, the spectral radius of the PFL closed loop's Poincare map at its
fixed point, is a function of the whole reference trajectory (and of wn)
with the gradient of `gait_gradient.lambda_and_gradient`. It is not a
function the NLP's structured derivatives can take (a dense row coupling
every knot, and each evaluation a Newton solve of simulated steps), so the
constraint is handled by sequential linearisation with a trust region:

1. at the current gait z_k (a feasible point of the NLP), lambda_k and its
   gradient g_k (q, dq, u and wn);
2. the subproblem: minimise COT(z) + nu g_k^T z subject to the NLP's
   constraints and |z - z_k| <= Delta s (componentwise; s = 1 rad, 1 rad/s,
   10 N m), a linear term in the objective and bounds on the variables, so
   the NLP keeps its block structure and its compiled derivatives. nu >= 0
   plays the multiplier of the linearised constraint: it is found by
   bisection (in log nu, each trial one warm-started NLP solve) such that the
   prediction lambda_k + g_k^T (z(nu) - z_k) meets lambda_max;
3. lambda at z(nu), re-measured by Newton on the simulated step from the
   gait's own first state (the orbit it is the reference of; a fixed point
   far from the gait's first posture is another orbit and counts as none):
   accepted
   when it falls by at least a tenth of the predicted decrease (or, once
   below lambda_max, when it stays below and the COT falls), with Delta
   doubled after a good prediction at the trust region's edge and quartered
   after a rejection.

It stops once lambda <= lambda_max with lambda within `band` of it (or the
gait's own COT optimum already satisfies it). With wn free in [lo, hi], wn
is one more variable of the linearisation: the lambda term is linear in it,
so with nu > 0 it moves to its trust interval's end that lowers lambda.

Every accepted gait is a converged solution of the NLP (all of
FORMULATION.md's constraints, checked by its report), with a modified
objective; at the end the trust region is inactive when the result is a
first-order point of the constrained problem (`trust_active`).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from .. import nlp
from ..gait import transcription as tr
from ..gait.optimize import (
    Continuation,
    build_solution,
    constraint_function,
    optimize,
    problem_functions,
    solver_options,
    static_key,
)
from ..gait.solution import GaitSolution
from ..gait.spec import GaitSpec
from ..model import BipedParams
from ..simulate import SimOptions
from .gait_gradient import gait_lambda, lambda_and_gradient

__all__ = ["Stability", "StableGait", "optimize_stable", "orbit_lambda"]

#: trust-region units of z: rad, rad/s, N m
_SCALE = {"q": 1.0, "dq": 1.0, "u": 10.0}


@dataclasses.dataclass(frozen=True)
class Stability:
    """The stability constraint lambda(gait, wn) <= `lambda_max` of `optimize_stable`.

    Attributes:
        lambda_max: the bound on the spectral radius (> 0; < 1 walks).
        wn: the PFL gain, rad/s: a number (fixed) or a pair (lo, hi) (free
            in that interval).
        zeta: the PFL damping (fixed).
        iterations: outer iterations (linearisations) at most.
        trust: the first trust-region radius Delta, in units of 1 rad, 1 rad/s
            and 10 N m; wn moves by at most Delta * 100 rad/s.
        band: stop once lambda_max * (1 - band) <= lambda <= lambda_max.
        bisections: NLP solves spent finding nu per outer iteration, at most.
        orbit_tol: rad; lambda counts only on the gait's own orbit: the fixed
            point's angles within this of the gait's first posture (on set 5 at
            N = 60 they are within 0.004 rad; the velocities differ more, by
            the impact and the tracking).
    """

    lambda_max: float
    wn: float | tuple = 80.0
    zeta: float = 1.0
    iterations: int = 15
    trust: float = 0.05
    band: float = 0.05
    bisections: int = 10
    orbit_tol: float = 0.02

    def __post_init__(self):
        lm = self.lambda_max
        if (
            isinstance(lm, bool)
            or not isinstance(lm, (int, float))
            or not (math.isfinite(lm) and lm > 0)
        ):
            raise ValueError(f"lambda_max must be a finite number > 0, got {lm!r}")
        lo, hi = self.wn_bounds
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise ValueError(f"wn must be a gain > 0 or an interval 0 < lo <= hi, got {self.wn!r}")
        if not (isinstance(self.iterations, int) and self.iterations >= 1):
            raise ValueError(f"iterations must be an int >= 1, got {self.iterations!r}")
        if not (isinstance(self.bisections, int) and self.bisections >= 1):
            raise ValueError(f"bisections must be an int >= 1, got {self.bisections!r}")
        if not (math.isfinite(self.trust) and self.trust > 0):
            raise ValueError(f"trust must be > 0, got {self.trust!r}")
        if not (0 < self.band < 1):
            raise ValueError(f"band must be in (0, 1), got {self.band!r}")
        if not (math.isfinite(self.zeta) and self.zeta > 0):
            raise ValueError(f"zeta must be > 0, got {self.zeta!r}")
        if not self.orbit_tol > 0:
            raise ValueError(f"orbit_tol must be > 0, got {self.orbit_tol!r}")

    @property
    def wn_bounds(self) -> tuple[float, float]:
        """(lo, hi) rad/s; lo == hi for a fixed gain."""
        w = self.wn
        if isinstance(w, (tuple, list)):
            if len(w) != 2:
                raise ValueError(f"wn must be a gain or a pair (lo, hi), got {w!r}")
            return float(w[0]), float(w[1])
        return float(w), float(w)


@dataclasses.dataclass(frozen=True)
class StableGait:
    """Result of `optimize_stable`.

    Attributes:
        solution: the last accepted gait (`GaitSolution`; a converged NLP
            solution with the objective COT + nu g^T z, so its `cot` is the
            gait's COT).
        start: the COT-optimal gait it started from.
        lam: lambda of `solution` at `wn` (re-measured by Newton).
        cot_sim: the simulated COT on that fixed point.
        wn: rad/s, the gain of `lam`.
        nu: the last accepted subproblem's weight on the linearised lambda.
        status: "converged" (lambda <= lambda_max, within `band` of it or at
            the COT optimum), "max_iterations", "trust_region_collapsed",
            "no_fixed_point" (lambda has no value at the start: no fixed
            point) or "start_failed" (the start gait did not converge).
        trust_active: the last accepted step ended on its trust region.
        history: one dict per outer iteration.
        fixed_point: x* (10,) of `solution` at `wn`.
        seconds: wall time, s.
        lambda_max: the bound it was solved for.
    """

    solution: GaitSolution
    start: GaitSolution
    lam: float
    cot_sim: float
    wn: float
    nu: float
    status: str
    trust_active: bool
    history: tuple
    fixed_point: np.ndarray
    seconds: float
    lambda_max: float

    @property
    def converged(self) -> bool:
        return (
            self.status == "converged"
            and self.solution.converged
            and math.isfinite(self.lam)
            and self.lam <= self.lambda_max
        )

    @property
    def cot(self) -> float:
        return self.solution.cot

    def summary(self) -> dict:
        """JSON-ready numbers of the result."""
        return {
            "status": self.status,
            "converged": self.converged,
            "lambda_max": self.lambda_max,
            "lambda": self.lam,
            "wn": self.wn,
            "cot_opt": self.solution.cot,
            "cot_sim": self.cot_sim,
            "start_cot_opt": self.start.cot,
            "nu": self.nu,
            "trust_active": self.trust_active,
            "max_violation": float(self.solution.report.max_violation),
            "outer_iterations": len(self.history),
            "seconds": self.seconds,
            "history": list(self.history),
        }


class _Trial(NamedTuple):
    """One subproblem solve at weight `nu`: its gait, whether it ended on the
    trust region, wn's move, and the linearised lambda it predicts."""

    nu: float
    solution: GaitSolution
    active: bool
    dwn: float
    predicted: float


def _weight_search(trial, nu0, *, cap, target, tol, solves) -> _Trial:
    """The trial of the smallest nu whose prediction meets `target`, by
    expansion (x10, up to `cap`) from `nu0` and then bisection in log nu
    between the last weight that missed it and the first that met it,
    stopping within `tol` of `target` or after `solves` trials. When no
    weight up to `cap` meets it (the trust region is too small for the
    bound), the trial at the largest weight tried whose solve converged."""
    best, n, lo = trial(min(nu0, cap)), 1, 0.0
    while best.predicted > target and n < solves and best.nu < cap:
        t = trial(min(10.0 * best.nu, cap))
        n += 1
        if not t.solution.converged:
            break
        lo, best = best.nu, t
    if best.predicted > target:
        return best
    hi = best.nu
    while n < solves and hi > 1.05 * max(lo, 1e-300):
        nu = math.sqrt(lo * hi) if lo > 0 else 0.1 * hi
        t, n = trial(nu), n + 1
        if t.predicted <= target and t.solution.converged:
            hi, best = nu, t
        else:
            lo = nu
        if abs(best.predicted - target) <= tol:
            break
    return best


def _subproblem(params, spec, z0, weights, c, lower, upper, options, multipliers, mu, push):
    """One solve of COT(z) + c^T z over the NLP with the bounds [lower, upper]."""
    key = static_key(spec)
    _, fun, _, _ = problem_functions(key)
    cons = constraint_function(key)
    data = tr.GaitData.make(params, spec)

    def objective(z, data, w, c):
        return fun(z, data, w) + jnp.dot(c, z)

    def constraints(z, data, w, c):
        return cons(z, data, w)

    return nlp.minimize(
        objective,
        z0,
        constraints=constraints,
        lower=lower,
        upper=upper,
        args=(data, weights, c),
        options=options,
        init_multipliers=multipliers,
        mu_init=mu,
        bound_push=push,
    )


_subproblem_jit = jax.jit(_subproblem, static_argnames=("options",))


def _scale(spec: GaitSpec):
    z = tr.zero_trajectory(spec)
    return np.asarray(
        tr.flatten(
            tr.Trajectory(
                q=jnp.full_like(z.q, _SCALE["q"]),
                dq=jnp.full_like(z.dq, _SCALE["dq"]),
                u=jnp.full_like(z.u, _SCALE["u"]),
            )
        )
    )


def _gradient_z(g, spec: GaitSpec):
    """The gradient of lambda in z's layout (the last input row, unused by the
    zero-order hold, gets 0)."""
    du = np.zeros((spec.n_inputs, 4))
    du[: spec.knots] = np.asarray(g.dlam_du)
    return np.asarray(
        tr.flatten(
            tr.Trajectory(q=jnp.asarray(g.dlam_dq), dq=jnp.asarray(g.dlam_ddq), u=jnp.asarray(du))
        )
    )


def _gait(sol: GaitSolution):
    n = sol.spec.knots
    return dict(t=np.asarray(sol.t), q=np.asarray(sol.q), dq=np.asarray(sol.dq), u=sol.u[:n])


def orbit_lambda(
    params: BipedParams,
    sol: GaitSolution,
    wn: float,
    *,
    zeta: float = 1.0,
    orbit_tol: float = 0.02,
    options: SimOptions = SimOptions(),
) -> float:
    """lambda of the PFL closed loop on `sol`'s own orbit at gain `wn` (rad/s):
    the fixed point Newton finds from the gait's first state, counted only when
    its angles are within `orbit_tol` rad of the gait's first posture; inf
    where there is none."""
    gait = _gait(sol)
    lam, _, ok, xs = gait_lambda(params, **gait, wn=float(wn), zeta=zeta, options=options)
    return float(lam) if bool(ok) and _on_own_orbit(xs, gait, orbit_tol) else math.inf


def _on_own_orbit(x_star, gait, orbit_tol) -> bool:
    # Newton can land on another orbit (a late touchdown): its x* is then far
    # from the gait's first posture
    return bool(np.max(np.abs(np.asarray(x_star)[:5] - gait["q"][0])) <= orbit_tol)


def optimize_stable(
    params: BipedParams,
    spec: GaitSpec,
    stability: Stability,
    init: GaitSolution | None = None,
    *,
    sim_options: SimOptions = SimOptions(),
    progress: bool | Callable[[str], None] = False,
) -> StableGait:
    """Minimise COT subject to the gait NLP and lambda(gait, wn) <= lambda_max.

    Args:
        params, spec: the biped and the problem, as for `optimize`.
        stability: the constraint (`Stability`).
        init: a converged `GaitSolution` of (params, spec) to start from
            (default: `optimize(params, spec)`, the COT optimum from the
            default guess; a stable optimum of the multi-start search is a
            good start too).
        sim_options: the simulator's options for lambda and its gradient.
        progress: one line per outer iteration (True: stderr; or a callable).

    Returns:
        a `StableGait` (check `.converged`).

    Raises:
        ValueError: bad `stability`, `init` of another spec.
    """
    if not isinstance(stability, Stability):
        raise ValueError(f"stability must be a Stability, got {type(stability).__name__}")
    if init is not None and (not isinstance(init, GaitSolution) or init.spec != spec):
        raise ValueError("init must be a GaitSolution of the same spec")
    say = (
        (lambda line: print(line, flush=True, file=sys.stderr))
        if progress is True
        else (progress or (lambda line: None))
    )
    t0 = time.perf_counter()
    start = optimize(params, spec) if init is None else init
    lo, hi = stability.wn_bounds
    lam_max = float(stability.lambda_max)

    def result(sol, lam, cot_sim, wn, nu, status, active, history, x):
        return StableGait(
            solution=sol,
            start=start,
            lam=float(lam),
            cot_sim=float(cot_sim),
            wn=float(wn),
            nu=float(nu),
            status=status,
            trust_active=bool(active),
            history=tuple(history),
            fixed_point=np.asarray(x),
            seconds=time.perf_counter() - t0,
            lambda_max=lam_max,
        )

    nan = float("nan")
    if not start.converged:
        return result(start, nan, nan, lo, 0.0, "start_failed", False, [], np.full(10, nan))

    def measure(sol, wn):
        # Newton from the gait's own first state: the orbit the gait is the
        # reference of (a feasible gait's first state is nearly a fixed point).
        # Started from the previous gait's fixed point instead, Newton can
        # follow another orbit as the gait changes, whose lambda says nothing
        # about this gait.
        gait = _gait(sol)
        g = lambda_and_gradient(params, **gait, wn=wn, zeta=stability.zeta, options=sim_options)
        own = _on_own_orbit(g.fixed_point, gait, stability.orbit_tol)
        return g if bool(g.converged) and own else None

    # the gain to start from: the interval's gain with the least lambda
    wn = lo
    if hi > lo:
        best = math.inf
        for w in np.linspace(lo, hi, 5):
            lam = orbit_lambda(
                params,
                start,
                float(w),
                zeta=stability.zeta,
                orbit_tol=stability.orbit_tol,
                options=sim_options,
            )
            if lam < best:
                best, wn = lam, float(w)
    g = measure(start, wn)
    if g is None:
        return result(start, nan, nan, wn, 0.0, "no_fixed_point", False, [], np.full(10, nan))

    options = solver_options(spec)
    weights = jnp.asarray(Continuation().stages(spec)[-1], float)
    base_lo, base_hi = (np.asarray(b) for b in tr.bounds(spec))
    scale = _scale(spec)
    warm_mu, warm_push = Continuation().warm_mu, options.warm_start_bound_push

    def solve(sol, c, delta):
        z = np.asarray(tr.flatten(sol.trajectory))
        lower = np.maximum(base_lo, z - delta * scale)
        upper = np.minimum(base_hi, z + delta * scale)
        m = sol.result.multipliers
        # the trust region's bounds are new: unit duals where a bound is new
        mult = nlp.Multipliers(
            eq=m.eq,
            ineq=m.ineq,
            lower=jnp.where(jnp.asarray(m.lower) > 0, m.lower, 1.0),
            upper=jnp.where(jnp.asarray(m.upper) > 0, m.upper, 1.0),
        )
        res = _subproblem_jit(
            params,
            spec,
            jnp.asarray(z),
            weights,
            jnp.asarray(c),
            jnp.asarray(lower),
            jnp.asarray(upper),
            options,
            mult,
            jnp.asarray(warm_mu),
            jnp.asarray(warm_push),
        )
        out = build_solution(params, spec, [res], [tuple(float(v) for v in weights)])
        z_new = np.asarray(tr.flatten(out.trajectory))
        active = bool(np.any(np.abs(z_new - z) >= 0.999 * delta * scale))
        return out, z_new - z, active

    sol, delta, nu_ref = start, float(stability.trust), 0.0
    history, status, active, nu_acc = [], "max_iterations", False, 0.0
    for k in range(stability.iterations):
        lam = float(g.lam)
        gz, gw = _gradient_z(g, spec), float(g.dlam_dwn)
        row = {
            "iteration": k,
            "lambda": lam,
            "cot_opt": sol.cot,
            "cot_sim": float(g.cot_sim),
            "wn": wn,
            "trust": delta,
        }
        history.append(row)
        say(
            f"[{k}] lambda {lam:.4f} (max {lam_max:g}), COT {sol.cot:.5f}, "
            f"COT_sim {float(g.cot_sim):.5f}, wn {wn:.1f}, trust {delta:.3g}"
        )
        if lam <= lam_max and (k == 0 or lam >= lam_max * (1 - stability.band)):
            status = "converged"
            break
        # wn's move for nu > 0: to the end of its trust interval that lowers lambda
        dw_max = delta * 100.0
        wn_step = 0.0 if hi == lo else float(np.clip(wn - np.sign(gw) * dw_max, lo, hi)) - wn

        def trial(nu, sol=sol, gz=gz, gw=gw, lam=lam, delta=delta, wn_step=wn_step):
            cand, dz, act = solve(sol, nu * gz, delta)
            dwn = wn_step if nu > 0 else 0.0
            return _Trial(nu, cand, act, dwn, lam + float(gz @ dz) + gw * dwn)

        # the weight at which a relative change of lambda costs as much as the COT
        unit = sol.cot / max(lam, 1e-12)
        best = _weight_search(
            trial,
            max(nu_ref, 1e-3 * unit),
            # beyond this the COT no longer counts: the subproblem is minimising lambda
            # alone, and its scaling degrades
            cap=1e4 * unit,
            target=lam_max * (1 - 0.5 * stability.band),
            tol=0.25 * stability.band * lam_max,
            solves=stability.bisections,
        )
        cand, act, dwn, pred = best.solution, best.active, best.dwn, best.predicted
        g_new = measure(cand, wn + dwn) if cand.converged else None
        lam_new = float(g_new.lam) if g_new is not None else math.inf
        if lam > lam_max:
            good = lam_new <= lam - 0.1 * (lam - pred)
        else:  # below the bound: take back COT without crossing it
            good = lam_new <= lam_max and cand.cot < sol.cot
        row |= {"nu": best.nu, "predicted": pred, "measured": lam_new, "accepted": bool(good)}
        if good:
            ratio = (lam - lam_new) / (lam - pred) if lam != pred else 1.0
            sol, g, wn, nu_ref, nu_acc, active = cand, g_new, wn + dwn, best.nu, best.nu, act
            if act and 0.75 <= ratio <= 1.25:
                delta *= 2.0
        else:
            delta /= 4.0
            if delta < 1e-4:
                status = "trust_region_collapsed"
                break
    return result(sol, g.lam, g.cot_sim, wn, nu_acc, status, active, history, g.fixed_point)
