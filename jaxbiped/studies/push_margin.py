"""Push margins: the largest forward impulse a closed-loop PFL walk recovers from.

For each gain wn and push point (hip, stance knee, torso), bisection on the
impulse magnitude over [0, max_impulse] N s. A push is applied `push_time` s
into the first step from the Poincare fixed point (found as in
`closed_loop.gain_study`: `warmup_steps` steps from the gait's initial state,
then Newton), and the walk goes on for `steps` steps. It is *recovered* as in
`gain_study`'s push check, over `steps` steps: no fall in any of them and
max|x_steps - x*| < `recover_tol` after the last one (x the post-impact state).
With `recover_tol` = inf, a walk that does not fall recovers.
"""

from __future__ import annotations

import dataclasses
import math

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import simulate as sim
from .. import stability
from ..control import PFL, Reference

POINTS = ("hip", "knee", "torso")


@dataclasses.dataclass(frozen=True)
class PushMargins:
    """Push margins of one gait, G gains by P push points.

    Attributes:
        gains: (G,) rad/s.
        points: the P push points.
        margins: (G, P) N s, the largest impulse found recovered; 0 where even
            the smallest tried fails or there is no fixed point; `max_impulse`
            where the largest is recovered (see `saturated`).
        lower, upper: (G, P) N s, the bracket: `lower` recovered (0: none
            tried was), `upper` failed (inf where saturated); NaN without a
            fixed point. upper - lower <= tol otherwise.
        saturated: (G, P) bool, a push of `max_impulse` is recovered.
        fixed_point_found: (G,) bool.
        fixed_points: (G, 10) the post-impact state x* each push starts from.
        spectral_radius: (G,) lambda at the fixed point.
        max_impulse, tol: N s; steps: steps walked after the push;
        recover_tol: the state distance max|x - x*| counted as back on the orbit
            (inf: not falling is recovering);
        push_time: s into the step; evaluations: vmapped walks of all pairs run.
    """

    gains: np.ndarray
    points: tuple
    margins: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    saturated: np.ndarray
    fixed_point_found: np.ndarray
    fixed_points: np.ndarray
    spectral_radius: np.ndarray
    max_impulse: float
    tol: float
    steps: int
    recover_tol: float
    push_time: float
    evaluations: int

    def rows(self):
        """JSON-ready rows, one per gain."""
        out = []
        for i, wn in enumerate(self.gains):
            row = {
                "wn": float(wn),
                "fixed_point_found": bool(self.fixed_point_found[i]),
                "lambda": float(self.spectral_radius[i]),
            }
            for j, p in enumerate(self.points):
                lo, hi = float(self.lower[i, j]), float(self.upper[i, j])
                row[f"push_{p}_margin"] = float(self.margins[i, j])
                row[f"push_{p}_bracket"] = [
                    None if math.isnan(lo) else lo,
                    None if not math.isfinite(hi) else hi,
                ]
                row[f"push_{p}_saturated"] = bool(self.saturated[i, j])
            out.append(row)
        return out


@eqx.filter_jit
def _fixed_points(params, ref, x0, gains, *, warmup_steps):
    def one(wn):
        return stability.fixed_point(params, PFL(ref, wn), x0, ref.t, warmup_steps=warmup_steps)

    fp = jax.vmap(one)(gains)
    return fp.fixed_point, fp.converged, fp.spectral_radius


@eqx.filter_jit
def _recovered(params, ref, gains, x_star, impulses, push_time, recover_tol, *, steps, points):
    """(G, P) bool: the push of impulses[g, p] N s at points[p] is recovered at gain g."""

    # The point is data (an index), so every (gain, point) pair is one walk of
    # a single compiled program, vmapped over both.
    index = jnp.asarray([sim.PUSH_POINTS.index(p) for p in points])

    def one(wn, xs, imp):
        ctrl = PFL(ref, wn)

        def at(point, magnitude):
            push = sim.make_push(point, magnitude=magnitude, time=push_time)
            w = sim.walk(params, ctrl, xs, ref.t, steps, push=push, push_step=0)
            err = jnp.max(jnp.abs(w.x_plus[-1] - xs))
            return ~jnp.any(w.fell) & jnp.isfinite(err) & (err < recover_tol)

        return jax.vmap(at)(index, imp)

    return jax.vmap(one)(gains, x_star, impulses)


_FLAGS = {
    "max_impulse": "--max-impulse",
    "tol": "--margin-tol",
    "steps": "--margin-steps",
    "push_time": "--push-time",
    "recover_tol": "--recover-tol",
    "gains": "--wn",
    "points": "points",
}


def check_options(
    t, gains, points=POINTS, *, max_impulse, tol, steps, push_time, recover_tol, flag=False
):
    """Validate `push_margins`' options (ValueError naming the field, or with `flag`
    the command-line option); returns the gains (G,) and the points as a tuple.
    The options have no defaults here: those are `push_margins`'."""

    def name(field):
        return _FLAGS[field] if flag else field

    g = np.asarray(gains, dtype=float)
    if g.ndim != 1 or g.size == 0 or not np.all(np.isfinite(g)) or not np.all(g > 0):
        raise ValueError(
            f"{name('gains')} must be a non-empty 1-D array of finite values > 0, got {gains!r}"
        )
    points = tuple(points)
    if not points or any(p not in POINTS for p in points) or len(set(points)) != len(points):
        raise ValueError(f"{name('points')} must be distinct names from {POINTS}, got {points!r}")
    for field, v in (("max_impulse", max_impulse), ("tol", tol)):
        if not (np.isscalar(v) and math.isfinite(float(v)) and float(v) > 0):
            raise ValueError(f"{name(field)} must be finite and > 0, got {v!r}")
    # inf is allowed: "recovered" is then "did not fall"
    if not (np.isscalar(recover_tol) and float(recover_tol) > 0):
        raise ValueError(
            f"{name('recover_tol')} must be > 0 (inf: no fall suffices), got {recover_tol!r}"
        )
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) or steps < 1:
        raise ValueError(f"{name('steps')} must be an integer >= 1, got {steps!r}")
    T = float(np.asarray(t)[-1])
    if not (np.isscalar(push_time) and 0.0 <= float(push_time) < T):
        raise ValueError(f"{name('push_time')} must be in [0, T) = [0, {T:g}) s, got {push_time!r}")
    return g, points


def push_margins(
    params,
    t,
    q,
    dq,
    u,
    gains,
    points=POINTS,
    *,
    max_impulse=40.0,
    tol=0.25,
    steps=20,
    push_time=0.1,
    recover_tol=1e-3,
    hold="still",
    interpolation="linear",
    warmup_steps=12,
    executor=None,
) -> PushMargins:
    """Largest forward impulse (N s) recovered, per gain and push point, by bisection.

    `t` (N+1,) s, `q`, `dq` (N+1, 5), `u` (N, 4): the optimized gait; `gains`
    (G,) rad/s; `points` from ("hip", "knee", "torso"); `hold`, `interpolation`:
    the PFL reference's (`control.Reference`). "Recovered": see the
    module docstring (no fall within `steps` steps, state within `recover_tol`
    of x* after them). A push of `max_impulse` is tried first; then
    ceil(log2(max_impulse / tol)) halvings of [0, max_impulse], each one jitted
    walk of every (gain, point) pair at once, leave a bracket of width <= tol.

    Bisection assumes recovery is monotone in the impulse; it need not be (a
    push can also land the walk on a luckier step), so the margin is the
    boundary bisection finds from [0, max_impulse], not necessarily the
    smallest impulse that fails. The error test is the least monotone part
    (the error left after `steps` steps can rise and fall with the impulse);
    `recover_tol=inf` judges falls only.

    `executor`: a `concurrent.futures.Executor` (`jaxbiped.distributed`):
    each gain's bisection is a task on it (`distributed.map_calls`), the
    margins the same as all gains at once here (`evaluations` is then the
    most any gain's task ran).
    """
    g, points = check_options(
        t,
        gains,
        points,
        max_impulse=max_impulse,
        tol=tol,
        steps=steps,
        push_time=push_time,
        recover_tol=recover_tol,
    )
    if (
        isinstance(warmup_steps, bool)
        or not isinstance(warmup_steps, (int, np.integer))
        or warmup_steps < 0
    ):
        raise ValueError(f"warmup_steps must be an integer >= 0, got {warmup_steps!r}")
    if executor is not None:
        from ..distributed import map_calls, on_host

        host = on_host(params)
        gait = tuple(np.asarray(a, float) for a in (t, q, dq, u))
        kw = dict(
            max_impulse=max_impulse,
            tol=tol,
            steps=steps,
            push_time=push_time,
            recover_tol=recover_tol,
            hold=hold,
            interpolation=interpolation,
            warmup_steps=warmup_steps,
        )
        calls = [(host, *gait, g[i : i + 1], points) for i in range(g.size)]
        return _joined(map_calls(push_margins, calls, kw, executor=executor, unit="gain"))
    ref = Reference(
        t=jnp.asarray(t, float), q=q, dq=dq, u=u, hold=hold, interpolation=interpolation
    )
    x0 = jnp.concatenate([jnp.asarray(q[0], float), jnp.asarray(dq[0], float)])
    gj = jnp.asarray(g)
    x_star, found, lam = _fixed_points(params, ref, x0, gj, warmup_steps=int(warmup_steps))
    found = np.asarray(found)

    def rec(imp):
        return np.asarray(
            _recovered(
                params,
                ref,
                gj,
                x_star,
                jnp.asarray(imp),
                jnp.asarray(float(push_time)),
                jnp.asarray(float(recover_tol)),
                steps=int(steps),
                points=points,
            )
        )

    shape = (g.size, len(points))
    lo, hi = np.zeros(shape), np.full(shape, float(max_impulse))
    top = rec(hi)
    evaluations = 1
    open_ = ~top & found[:, None]  # pairs still to bisect
    n = max(0, math.ceil(math.log2(float(max_impulse) / float(tol))))
    for _ in range(n if open_.any() else 0):
        evaluations += 1
        mid = 0.5 * (lo + hi)
        ok = rec(mid)
        lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
    f = found[:, None]
    sat = top & f
    lower = np.where(f, np.where(sat, float(max_impulse), lo), np.nan)
    upper = np.where(f, np.where(sat, np.inf, hi), np.nan)
    return PushMargins(
        gains=g,
        points=points,
        margins=np.where(f, lower, 0.0),
        lower=lower,
        upper=upper,
        saturated=sat,
        fixed_point_found=found,
        fixed_points=np.asarray(x_star),
        spectral_radius=np.asarray(lam),
        max_impulse=float(max_impulse),
        tol=float(tol),
        steps=int(steps),
        recover_tol=float(recover_tol),
        push_time=float(push_time),
        evaluations=evaluations,
    )


def _joined(parts: list[PushMargins]) -> PushMargins:
    """One `PushMargins` of the gains of `parts` (each of the same gait and options)."""
    stacked = ("gains", "margins", "lower", "upper", "saturated", "fixed_point_found")
    stacked += ("fixed_points", "spectral_radius")
    first = parts[0]
    return dataclasses.replace(
        first,
        **{f: np.concatenate([getattr(m, f) for m in parts]) for f in stacked},
        evaluations=max(m.evaluations for m in parts),
    )
