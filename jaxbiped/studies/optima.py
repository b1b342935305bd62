"""The closed loop of every distinct optimum of a multi-start search, and the choice of one.

`assess_optima` runs `gain_study_many` on the optima of a `MultiStartResult`
(one jitted computation `vmap`ped over the optima and the gains on an
accelerator; on a CPU the optima run one after another through the compiled
program of `gain_study`, `vmap`ped over the gains, so that an optimum far from
walking does not hold up the others): at each gain wn, lambda
and COT_sim on the Poincare fixed point, whether a `walk_steps`-step walk from
the optimum's own initial state stays up, and whether the walk recovers from
each of the three 10 N s pushes of the paper (hip, stance knee, torso).

`choose` applies the rule of `jaxbiped optimize --starts`: the lowest-COT
optimum that walks stably (lambda < 1 at some gain, on a fixed point that is
the gait's own orbit: its step length and duration within `ORBIT_RTOL` of the
gait's), or the lowest-COT optimum when none does.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..gait.multistart import MultiStartResult, Optimum
from .closed_loop import gain_study_many

#: The default gains of the assessment (rad/s).
DEFAULT_GAINS = (60.0, 70.0, 80.0, 90.0, 100.0)
#: A fixed point is on the gait's own orbit when its step length and duration are
#: within this fraction of the gait's stride and duration. The closed loop from a
#: gait's start can settle on another orbit (a shorter, slower step at several times
#: the COT); lambda there says nothing about the gait.
ORBIT_RTOL = 0.02
PUSH_POINTS = ("hip", "knee", "torso")


@dataclasses.dataclass(frozen=True)
class Assessment:
    """The closed loop of one optimum at each gain of `gains`.

    Attributes:
        rank: the optimum's rank in its `MultiStartResult`.
        gains: (G,) wn in rad/s.
        lam: (G,) lambda on the fixed point (nan where none was found).
        cot_sim: (G,) simulated COT on the fixed point (nan where none).
        on_orbit: (G,) a fixed point was found and it is the gait's own orbit:
            step length and duration within `ORBIT_RTOL` of the gait's.
        step_length, step_duration: (G,) m and s, of the step from the fixed
            point (nan where none was found).
        walks: (G,) the walk from the optimum's initial state stayed up.
        recovered: {point: (G,) bool} on the gait's own orbit, the walk
            recovered from the push there.
        rows: the `gain_study` rows, for the full detail.
    """

    rank: int
    gains: np.ndarray
    lam: np.ndarray
    cot_sim: np.ndarray
    on_orbit: np.ndarray
    step_length: np.ndarray
    step_duration: np.ndarray
    walks: np.ndarray
    recovered: dict
    rows: tuple

    @property
    def stable(self) -> np.ndarray:
        """(G,) lambda < 1 on the gait's own orbit."""
        return self.on_orbit & np.isfinite(self.lam) & (self.lam < 1.0)

    @property
    def walks_stably(self) -> bool:
        return bool(self.stable.any())

    def summary(self) -> dict:
        """JSON-ready numbers of the assessment (lists per gain)."""
        return {
            "gains": self.gains.tolist(),
            "lambda": [None if not np.isfinite(x) else float(x) for x in self.lam],
            "cot_sim": [None if not np.isfinite(x) else float(x) for x in self.cot_sim],
            "on_orbit": self.on_orbit.tolist(),
            "step_length": [None if not np.isfinite(x) else float(x) for x in self.step_length],
            "step_duration": [None if not np.isfinite(x) else float(x) for x in self.step_duration],
            "walks": self.walks.tolist(),
            "stable": self.stable.tolist(),
            "recovered": {p: v.tolist() for p, v in self.recovered.items()},
            "walks_stably": self.walks_stably,
        }


def _check_gains(gains) -> np.ndarray:
    g = np.atleast_1d(np.asarray(gains, float))
    if g.ndim != 1 or g.size == 0 or not np.all(np.isfinite(g)) or np.any(g <= 0):
        raise ValueError(f"gains must be a non-empty list of positive numbers, got {gains!r}")
    return g


def assess_optima(
    result: MultiStartResult,
    gains=DEFAULT_GAINS,
    *,
    walk_steps: int = 10,
    push_impulse: float = 10.0,
    push_steps: int = 12,
    hold: str = "still",
    vectorize: bool | None = None,
    executor=None,
) -> list[Assessment]:
    """The `Assessment` of every optimum of `result`, in rank order.

    `vectorize`: `vmap` over the optima (default: on an accelerator only; see
    `gain_study_many`); `executor`: each optimum's study a task on this
    `concurrent.futures.Executor` instead.
    """
    if not isinstance(result, MultiStartResult):
        raise ValueError(f"result must be a MultiStartResult, got {type(result).__name__}")
    return assess(
        result.params,
        result.optima,
        gains,
        walk_steps=walk_steps,
        push_impulse=push_impulse,
        push_steps=push_steps,
        hold=hold,
        vectorize=vectorize,
        executor=executor,
    )


def assess(
    params,
    optima,
    gains=DEFAULT_GAINS,
    *,
    walk_steps: int = 10,
    push_impulse: float = 10.0,
    push_steps: int = 12,
    hold: str = "still",
    vectorize: bool | None = None,
    executor=None,
) -> list[Assessment]:
    """`assess_optima` of any optima of one knot grid: each with `.rank` and a
    `.solution` holding `t`, `q`, `dq`, `u` (another solver's optima too)."""
    g = _check_gains(gains)
    if not optima:
        return []
    sols = [o.solution for o in optima]
    rows = gain_study_many(
        params,
        sols[0].t,
        np.stack([s.q for s in sols]),
        np.stack([s.dq for s in sols]),
        np.stack([s.u for s in sols]),
        g,
        hold=hold,
        warmup_steps=walk_steps,
        push_points=PUSH_POINTS,
        push_impulse=push_impulse,
        push_steps=push_steps,
        vectorize=vectorize,
        executor=executor,
    )
    out = []
    for opt, rr in zip(optima, rows, strict=True):
        sol = opt.solution
        found = np.array([r["fixed_point_found"] for r in rr])
        lam = np.where(found, [r["lambda"] for r in rr], np.nan)
        cot = np.where(found, [r["cot_sim"] for r in rr], np.nan)
        length = np.array([r["step_length_m"] for r in rr])
        duration = np.array([r["step_duration_s"] for r in rr])
        stride, period = float(sol.spec.stride), float(sol.t[-1] - sol.t[0])
        on_orbit = (
            found
            & (np.abs(length - stride) <= ORBIT_RTOL * stride)
            & (np.abs(duration - period) <= ORBIT_RTOL * period)
        )
        out.append(
            Assessment(
                rank=opt.rank,
                gains=g,
                lam=lam,
                cot_sim=cot,
                on_orbit=on_orbit,
                step_length=np.where(found, length, np.nan),
                step_duration=np.where(found, duration, np.nan),
                walks=np.array([not r["walk_from_nominal_fell"] for r in rr]),
                recovered={
                    p: on_orbit & np.array([r[f"push_{p}_recovered"] for r in rr])
                    for p in PUSH_POINTS
                },
                rows=tuple(rr),
            )
        )
    return out


def optimum_record(opt: Optimum, assessment: Assessment) -> dict:
    """JSON-ready record of one distinct optimum: rank, the starts that reached it,
    COT (regularised and not), traits and the closed loop of `assessment`."""
    return {
        "rank": opt.rank,
        "starts": list(opt.starts),
        "count": opt.count,
        "cot": float(opt.cot),
        "cot_unregularised": float(opt.solution.cot_unregularised),
        "traits": dataclasses.asdict(opt.traits),
        "closed_loop": assessment.summary(),
    }


def choose(result: MultiStartResult, assessments) -> tuple[Optimum | None, str]:
    """The optimum `optimize --starts` writes as `gait.npz`, and the rule that chose it."""
    if not result.optima:
        return None, "no start converged"
    for opt, a in zip(result.optima, assessments, strict=True):
        if a.walks_stably:
            return opt, (
                "the lowest-COT optimum that walks stably (lambda < 1 at some gain, "
                "on its own orbit)"
            )
    return result.optima[0], "the lowest-COT optimum (none walks stably at these gains)"
