"""The paper's section-IV claims, checked against our numbers (pure functions on plain data).

Each check returns a `Claim`: the claim in words, a verdict
(``"reproduced"``, ``"not reproduced"`` or ``"inconclusive"`` when too few
converged points exist to decide) and the numbers it was decided on. The
thresholds below are fixed before looking at any result and stated in the
report; nothing here is tuned to a particular run.

Inputs are plain dicts/lists:

- `gaits`: {set: {"converged": bool, "cot": float, ...}} (Table II);
- `closed`: {set: [row, ...]} with rows of `closed_loop.gain_study`
  ("wn", "lambda", "fixed_point_found", "cot_sim");
- `sweep`: {"masses": [(5,)...], "converged": [...], "cot": [...]}.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

REPRODUCED, NOT_REPRODUCED, INCONCLUSIVE = "reproduced", "not reproduced", "inconclusive"
#: A least-squares line "fits" when R^2 is at least this.
LINEAR_R2 = 0.9
#: "Flat": the fitted line changes by less than this fraction of the mean COT over the sweep.
FLAT_RELATIVE_CHANGE = 0.10
#: Fewest converged points for a trend claim.
MIN_POINTS = 3


@dataclasses.dataclass(frozen=True)
class Claim:
    """One claim: `text` (the paper's), `verdict`, `evidence` (our numbers, in words)."""

    text: str
    verdict: str
    evidence: str


def _converged_cots(gaits):
    return {k: g["cot"] for k, g in gaits.items() if g["converged"] and math.isfinite(g["cot"])}


def lowest_cot(gaits, expected=5) -> Claim:
    """Set `expected` has the lowest optimized COT (Table II) among the converged sets."""
    cots = _converged_cots(gaits)
    failed = sorted(k for k in gaits if k not in cots)
    text = f"Set {expected} has the lowest optimized COT (Table II)"
    note = f"; failed: {failed}" if failed else ""
    if expected not in cots:
        return Claim(text, INCONCLUSIVE, f"set {expected} did not converge{note}")
    best = min(cots, key=cots.get)
    ev = ", ".join(f"set {k}: {v:.4f}" for k, v in sorted(cots.items())) + note
    return Claim(
        text, REPRODUCED if best == expected else NOT_REPRODUCED, f"lowest is set {best} ({ev})"
    )


def walking_orbit(row) -> bool:
    """A closed-loop row describes a walking orbit: a fixed point was found, with finite
    lambda and a forward step (step length > 0, so COT > 0). Newton can also converge to
    orbits that step backwards (negative step length and COT); those are not gaits."""
    return (
        bool(row["fixed_point_found"])
        and math.isfinite(row["lambda"])
        and math.isfinite(row["cot_sim"])
        and row["cot_sim"] > 0
        and row.get("step_length_m", 1.0) > 0
    )


def _valid_rows(rows):
    return [r for r in rows if walking_orbit(r)]


def mean_lambda(closed):
    """{set: mean lambda over the gains with a walking orbit} (sets without any left out)."""
    out = {}
    for k, rows in closed.items():
        v = _valid_rows(rows)
        if v:
            out[k] = float(np.mean([r["lambda"] for r in v]))
    return out


def fastest_convergence(closed, expected=2) -> Claim:
    """Set `expected` has the smallest lambda (mean over wn) of the closed loop."""
    lam = mean_lambda(closed)
    text = f"Set {expected} converges fastest (smallest lambda, mean over wn)"
    if expected not in lam:
        return Claim(
            text, INCONCLUSIVE, f"set {expected} has no walking closed-loop orbit at any gain"
        )
    best = min(lam, key=lam.get)
    ev = ", ".join(f"set {k}: {v:.3f}" for k, v in sorted(lam.items()))
    return Claim(
        text, REPRODUCED if best == expected else NOT_REPRODUCED, f"smallest is set {best} ({ev})"
    )


def pareto_mask(x, y):
    """Boolean mask of the points not dominated in (minimise x, minimise y)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    keep = np.zeros(x.size, bool)
    for i in range(x.size):
        dominated = (x <= x[i]) & (y <= y[i]) & ((x < x[i]) | (y < y[i]))
        keep[i] = not dominated.any()
    return keep


def pareto_points(closed):
    """(set, wn, lambda, cot_sim, on_front) for every closed-loop point with a walking orbit."""
    pts = [
        (k, r["wn"], r["lambda"], r["cot_sim"])
        for k, rows in sorted(closed.items())
        for r in _valid_rows(rows)
    ]
    if not pts:
        return []
    mask = pareto_mask([p[2] for p in pts], [p[3] for p in pts])
    return [(*p, bool(m)) for p, m in zip(pts, mask, strict=True)]


def pareto_sets(closed, expected=(2, 3, 5)) -> Claim:
    """The Pareto frontier of (lambda, simulated COT) is formed by exactly the sets `expected`."""
    pts = pareto_points(closed)
    text = f"The COT-lambda Pareto frontier is formed by sets {', '.join(map(str, expected))}"
    if not pts:
        return Claim(text, INCONCLUSIVE, "no walking closed-loop orbit at any gain")
    front = sorted({p[0] for p in pts if p[4]})
    ev = f"frontier sets {front} ({sum(p[4] for p in pts)} of {len(pts)} points on it)"
    return Claim(text, REPRODUCED if front == sorted(expected) else NOT_REPRODUCED, ev)


def _fit(x, y):
    """Least-squares line: slope, intercept, R^2."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    A = np.stack([x, np.ones_like(x)], axis=1)
    (a, b), *_ = np.linalg.lstsq(A, y, rcond=None)
    ss = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(np.sum((y - (a * x + b)) ** 2)) / ss if ss > 0 else 1.0
    return float(a), float(b), r2


def sweep_trend(sweep, link):
    """Converged (mass of `link` ("femur" | "tibia"), COT) pairs and the line fit, or None."""
    col = {"femur": 0, "tibia": 2}[link]
    m = np.asarray(sweep["masses"], float)[:, col]
    ok = np.asarray(sweep["converged"], bool) & np.isfinite(np.asarray(sweep["cot"], float))
    x, y = m[ok], np.asarray(sweep["cot"], float)[ok]
    if x.size < MIN_POINTS or np.ptp(x) == 0:
        return x, y, None
    return x, y, _fit(x, y)


def linear_in_tibia(sweep) -> Claim:
    """COT increases linearly with tibia mass (R^2 >= LINEAR_R2, positive slope)."""
    text = "COT increases linearly with tibia mass (femur and total mass fixed)"
    x, y, fit = sweep_trend(sweep, "tibia")
    if fit is None:
        return Claim(text, INCONCLUSIVE, f"{x.size} converged points (need {MIN_POINTS})")
    a, _, r2 = fit
    ok = a > 0 and r2 >= LINEAR_R2
    return Claim(
        text,
        REPRODUCED if ok else NOT_REPRODUCED,
        f"slope {a:+.4f} per kg, R^2 {r2:.3f} over {x.size} points (need slope > 0, R^2 >= {LINEAR_R2})",
    )


def flat_in_femur(sweep) -> Claim:
    """COT is flat in femur mass: the fitted change over the sweep < FLAT_RELATIVE_CHANGE of the mean."""
    text = "COT stays close to flat as femur mass varies (tibia and total mass fixed)"
    x, y, fit = sweep_trend(sweep, "femur")
    if fit is None:
        return Claim(text, INCONCLUSIVE, f"{x.size} converged points (need {MIN_POINTS})")
    a, _, r2 = fit
    change = abs(a) * float(np.ptp(x)) / float(np.mean(y))
    return Claim(
        text,
        REPRODUCED if change < FLAT_RELATIVE_CHANGE else NOT_REPRODUCED,
        f"fitted change {100 * change:.1f}% of the mean COT over {np.ptp(x):g} kg "
        f"(slope {a:+.4f} per kg, {x.size} points; need < {100 * FLAT_RELATIVE_CHANGE:.0f}%)",
    )


def cot_decreasing_in_wn(closed) -> Claim:
    """The simulated COT decreases monotonically with wn, for every set."""
    text = "Simulated COT decreases monotonically as wn increases (every set)"
    per_set, bad = [], []
    for k, rows in sorted(closed.items()):
        v = sorted(_valid_rows(rows), key=lambda r: r["wn"])
        if len(v) < 2:
            continue
        c = np.array([r["cot_sim"] for r in v])
        mono = bool(np.all(np.diff(c) < 0))
        per_set.append(k)
        if not mono:
            bad.append(k)
    if not per_set:
        return Claim(text, INCONCLUSIVE, "no set has two gains with a walking orbit")
    ev = (
        f"monotone for sets {[k for k in per_set if k not in bad]}, not for sets {bad}"
        if bad
        else f"monotone for sets {per_set}"
    )
    return Claim(text, NOT_REPRODUCED if bad else REPRODUCED, ev)


def lowest_ratio(closed, gaits, expected=5) -> Claim:
    """Set `expected` has the lowest simulated/optimized COT ratio (mean over wn)."""
    text = f"Set {expected} has the lowest simulated/optimized COT ratio"
    ratios = {}
    for k, rows in closed.items():
        v = _valid_rows(rows)
        g = gaits.get(k)
        if v and g and g["converged"]:
            ratios[k] = float(np.mean([r["cot_sim"] for r in v])) / g["cot"]
    if expected not in ratios:
        return Claim(
            text, INCONCLUSIVE, f"set {expected} has no converged gait with a walking orbit"
        )
    best = min(ratios, key=ratios.get)
    ev = ", ".join(f"set {k}: {v:.2f}" for k, v in sorted(ratios.items()))
    return Claim(
        text, REPRODUCED if best == expected else NOT_REPRODUCED, f"lowest is set {best} ({ev})"
    )


def lqr_falls(lqr, low=3, high=6) -> Claim:
    """TVLQR about the optimum falls after `low` to `high` steps (paper section IV-A)."""
    text = f"TVLQR (linearised at the knots) falls after {low} to {high} steps"
    steps = {k: r["steps_before_fall"] for k, r in lqr.items()}
    if not steps:
        return Claim(text, INCONCLUSIVE, "no LQR walk")
    within = all(s is not None and low <= s <= high for s in steps.values())
    ev = ", ".join(
        f"set {k}: " + (f"fell after {s} steps" if s is not None else "did not fall")
        for k, s in sorted(steps.items())
    )
    return Claim(text, REPRODUCED if within else NOT_REPRODUCED, ev)


def all_claims(gaits, closed, femur_sweep, tibia_sweep, lqr):
    """Every claim, in the report's order."""
    return [
        lowest_cot(gaits),
        lowest_ratio(closed, gaits),
        fastest_convergence(closed),
        pareto_sets(closed),
        linear_in_tibia(tibia_sweep),
        flat_in_femur(femur_sweep),
        cot_decreasing_in_wn(closed),
        lqr_falls(lqr),
    ]
