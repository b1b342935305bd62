"""The paper's qualitative observations about its optimal gaits, as measurements.

Section IV of the paper lists features of its set-5 gait (swing foot grazing
the clearance, COM path flattening mid-stride, late "toe-off" rise of the
stance-leg velocities, stance hip torque peaking near -100 N m) and of other
formulations (the u^2 cost smoother with a higher COT, first-order hold more
oscillatory). Each is turned here into a number with a stated threshold, so
"found" or "not found" is a measurement anyone can rerun, not a reading of a
plot. The thresholds are choices of this module, written next to each check.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from ..gait import transcription as tr
from ..gait.solution import GaitSolution
from ..model import com_position, swing_foot_position


@dataclasses.dataclass(frozen=True)
class Feature:
    """One observation: the paper's claim, whether it was found, and the evidence."""

    claim: str
    found: bool | None  # None: not checked (a needed solution is missing or failed)
    evidence: str
    values: dict


def _mid(n: int, lo=0.25, hi=0.75):
    return slice(int(round(lo * n)), int(round(hi * n)) + 1)


def swing_foot_grazes(sol: GaitSolution, tol=1e-6) -> Feature:
    """Clearance active (within `tol` m) at some knot of the middle half of the step."""
    n, spec = sol.spec.knots, sol.spec
    heights = np.asarray(jax.vmap(lambda q: swing_foot_position(q, sol.params)[1])(sol.q))
    gap = heights - float(spec.clearance)
    k = np.arange(n + 1)
    mid = (k >= n // 4) & (k <= 3 * n // 4)
    active = np.flatnonzero(mid & (np.abs(gap) <= tol))
    found = active.size > 0
    return Feature(
        "swing foot grazes the 2 cm clearance mid-step",
        found,
        (
            f"clearance active at knots {active.tolist()} (of {n})"
            if found
            else f"smallest gap in the middle half {gap[mid].min():.2e} m"
        ),
        {"active_knots": active.tolist(), "min_gap_mid_m": float(gap[mid].min())},
    )


def com_flattens(sol: GaitSolution, ratio_max=0.5) -> Feature:
    """COM height varies over the middle half of the step by less than
    `ratio_max` times the variation of the arc a rigid inverted pendulum
    (stance foot at the origin, radius = mid-step COM distance) would follow
    over the same horizontal span."""
    com = np.asarray(jax.vmap(lambda q: com_position(q, sol.params))(sol.q))
    n = sol.spec.knots
    x, y = com[_mid(n), 0], com[_mid(n), 1]
    r = float(np.hypot(*com[n // 2]))
    arc = np.sqrt(np.maximum(r**2 - x**2, 0.0))
    ratio = float(np.ptp(y) / np.ptp(arc))
    return Feature(
        "COM path flattens mid-stride instead of following an arc",
        ratio < ratio_max,
        f"mid-step COM height range {np.ptp(y) * 1e3:.2f} mm vs {np.ptp(arc) * 1e3:.2f} mm "
        f"for a pendulum arc (ratio {ratio:.2f}; threshold {ratio_max})",
        {"com_range_m": float(np.ptp(y)), "arc_range_m": float(np.ptp(arc)), "ratio": ratio},
    )


def late_toe_off(sol: GaitSolution, ratio_min=2.0, tail=0.1) -> Feature:
    """The stance-leg joint speeds |dq1|, |dq3| in the last `tail` of the step
    reach more than `ratio_min` times their largest value over the rest of
    the step after the first `tail` (the start is excluded: impact)."""
    n = sol.spec.knots
    k0 = int(round((1 - tail) * n))
    k1 = int(round(tail * n))
    vals = {}
    for j, name in ((0, "dq1"), (2, "dq3")):
        v = np.abs(sol.dq[:, j])
        vals[name] = float(v[k0:].max() / max(v[k1:k0].max(), 1e-12))
    best = max(vals.values())
    return Feature(
        "stance-leg velocities rise sharply at the end of the step (toe-off)",
        best > ratio_min,
        "peak speed in the last 10% / peak over 10-90%: "
        + ", ".join(f"{k} {v:.2f}" for k, v in vals.items())
        + f" (threshold {ratio_min})",
        vals,
    )


def stance_hip_torque_peak(sol: GaitSolution, early=0.25, lo=-150.0, hi=-67.0) -> Feature:
    """The most negative stance hip torque u1 during the first `early` s lies
    in [lo, hi] N m (within a factor 1.5 of the paper's -100 N m)."""
    t = np.asarray(sol.t[: sol.u.shape[0]])
    u1 = sol.u[:, 0]
    peak = float(u1[t < early].min())
    return Feature(
        "stance hip torque peaks near -100 N m (first 0.25 s)",
        lo <= peak <= hi,
        f"min u1 over t < {early} s: {peak:.1f} N m (window [{lo:.0f}, {hi:.0f}]); "
        f"over the whole step {float(u1.min()):.1f}, max {float(u1.max()):.1f} N m",
        {"u1_min_early_Nm": peak, "u1_min_Nm": float(u1.min()), "u1_max_Nm": float(u1.max())},
    )


def roughness(sol: GaitSolution) -> float:
    """Total variation of the torques, sum_k sum_n |u_n(k+1) - u_n(k)| (N m)."""
    return float(np.abs(np.diff(sol.u[: sol.spec.knots], axis=0)).sum())


def oscillation(sol: GaitSolution) -> int:
    """Number of sign changes of the torque increments, summed over joints."""
    d = np.diff(sol.u[: sol.spec.knots], axis=0)
    d = np.where(np.abs(d) < 1e-6 * max(np.abs(d).max(), 1e-12), 0.0, d)
    s = np.sign(d)
    return int(sum(np.count_nonzero(s[1:, j] * s[:-1, j] < 0) for j in range(d.shape[1])))


def _unreg_cot(sol):
    data = tr.GaitData.make(sol.params, sol.spec)
    return float(tr.cot_unregularised(sol.trajectory, data, sol.spec))


def u2_smoother(cot_sol: GaitSolution, u2_sol: GaitSolution | None) -> Feature:
    """u^2 optimum: smaller torque total variation and higher (unregularised) COT."""
    claim = "the u^2 cost gives a smoother gait with a higher COT"
    if u2_sol is None or not u2_sol.converged:
        return Feature(claim, None, "u^2 solve missing or not converged", {})
    c_cot, c_u2 = _unreg_cot(cot_sol), _unreg_cot(u2_sol)
    r_cot, r_u2 = roughness(cot_sol), roughness(u2_sol)
    return Feature(
        claim,
        (r_u2 < r_cot) and (c_u2 > c_cot),
        f"COT {c_u2:.4f} (u^2) vs {c_cot:.4f} (COT cost); torque total variation "
        f"{r_u2:.0f} vs {r_cot:.0f} N m",
        {"cot_u2": c_u2, "cot_cot": c_cot, "tv_u2": r_u2, "tv_cot": r_cot},
    )


def foh_oscillatory(zoh_sol: GaitSolution, foh_sol: GaitSolution | None) -> Feature:
    """First-order hold optimum: more sign changes of the torque increments
    (and a larger total variation) than the zero-order hold one."""
    claim = "first-order hold gives a more oscillatory gait than zero-order hold"
    if foh_sol is None or not foh_sol.converged:
        return Feature(claim, None, "first-order-hold solve missing or not converged", {})
    o_z, o_f = oscillation(zoh_sol), oscillation(foh_sol)
    r_z, r_f = roughness(zoh_sol), roughness(foh_sol)
    w = foh_sol.spec.rate_weight
    return Feature(
        claim,
        (o_f > o_z) and (r_f > r_z),
        f"sign changes of torque increments {o_f} (FOH, rate weight {w:g}) vs {o_z} (ZOH); "
        f"total variation {r_f:.0f} vs {r_z:.0f} N m",
        {
            "oscillation_foh": o_f,
            "oscillation_zoh": o_z,
            "tv_foh": r_f,
            "tv_zoh": r_z,
            "foh_rate_weight": w,
        },
    )


def gait_features(
    sol: GaitSolution, *, u2: GaitSolution | None = None, foh: GaitSolution | None = None
) -> list[Feature]:
    """All checks on the COT optimum `sol` (ZOH), with the u^2 and first-order-hold
    optima of the same masses for the comparisons (None: reported as not checked)."""
    if not isinstance(sol, GaitSolution):
        raise ValueError(f"sol must be a GaitSolution, got {type(sol).__name__}")
    return [
        swing_foot_grazes(sol),
        com_flattens(sol),
        late_toe_off(sol),
        stance_hip_torque_peak(sol),
        u2_smoother(sol, u2),
        foh_oscillatory(sol, foh),
    ]


def markdown(features: list[Feature]) -> str:
    """A Markdown table: claim | found | evidence."""
    mark = {True: "found", False: "not found", None: "not checked"}
    rows = ["| paper's observation | result | evidence |", "|---|---|---|"]
    rows += [f"| {f.claim} | {mark[f.found]} | {f.evidence} |" for f in features]
    return "\n".join(rows)
