"""`GaitSolution`: an optimized step with its solver status and constraint report."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from .. import nlp
from ..model import BipedParams
from . import transcription as tr
from .spec import GaitSpec, Trajectory


@dataclasses.dataclass(frozen=True)
class StageInfo:
    """One continuation stage: cost, eps^2, solver status, iterations, objective."""

    cost: str
    eps2: float
    status: str
    iterations: int
    objective: float


@dataclasses.dataclass(frozen=True)
class ConstraintReport:
    """How well the solution meets the spec (all constraints, redundant ones included).

    **Fields:** `max_violation` (scaled units: forces / M g, metres, rad, rad/s),
    `min_clearance` (m, swing-foot height minus the required one, minimum over
    knots 1..N-1), `min_normal_force` (N), `periodicity_error` (max abs over
    q, dq), `normal_impulse` (N s), `liftoff_velocity` (m/s, vertical),
    `worst` (the five largest violations as (label, value)).
    """

    max_violation: float
    min_clearance: float
    min_normal_force: float
    periodicity_error: float
    normal_impulse: float
    liftoff_velocity: float
    worst: tuple

    def describe(self) -> str:
        lines = [f"{label}: {value:.3g}" for label, value in self.worst if value > 0]
        return "; ".join(lines) if lines else "all constraints met"


def _violations(traj: Trajectory, data, spec: GaitSpec):
    full = dataclasses.replace(spec, redundant_constraints=True)
    eq_labels, in_labels = tr.constraint_labels(full, data)
    z = tr.flatten(traj)
    eq, ineq = tr.constraints(z, data, full)
    eq, ineq = np.abs(np.asarray(eq)), np.maximum(-np.asarray(ineq), 0.0)
    lower, upper = (np.asarray(b) for b in tr.bounds(spec))
    zb = np.asarray(z)
    bound = np.maximum(np.maximum(lower - zb, zb - upper), 0.0)
    names = ["q", "dq", "u"]
    shapes = [traj.q.shape, traj.dq.shape, traj.u.shape]
    bound_labels = []
    for name, (rows, cols) in zip(names, shapes):
        bound_labels += [f"bound, {name}[{r}, {c}]" for r in range(rows) for c in range(cols)]
    labels = eq_labels + in_labels + bound_labels
    return labels, np.concatenate([eq, ineq, bound])


def constraint_report(traj: Trajectory, data, spec: GaitSpec, result=None) -> ConstraintReport:
    labels, viol = _violations(traj, data, spec)
    order = np.argsort(-viol)[:5]
    feet = np.asarray(tr.foot_heights(traj, data))
    lower = np.asarray(tr._height_lower(spec, data.clearance))
    forces = np.asarray(tr.normal_forces(traj, data, spec))
    from .. import model

    imp = model.impact(traj.q[-1], traj.dq[-1], data.params)
    periodic = np.concatenate([np.asarray(imp.q_plus - traj.q[0]), np.asarray(imp.dq_plus - traj.dq[0])])
    return ConstraintReport(
        max_violation=float(viol.max()),
        min_clearance=float(np.min(feet[1:-1, 1] - lower[1:-1])),
        min_normal_force=float(forces[:, 1].min()),
        periodicity_error=float(np.abs(periodic).max()),
        normal_impulse=float(imp.impulse[1]),
        liftoff_velocity=float(imp.liftoff_velocity[1]),
        worst=tuple((labels[i], float(viol[i])) for i in order),
    )


@dataclasses.dataclass(frozen=True)
class GaitSolution:
    """An optimized walking step.

    **Fields:** `t` (N+1,) s, `q` (N+1, 5) rad, `dq` (N+1, 5) rad/s, `u` (N, 4) N m;
    `cot` (regularised, the optimized value) and `cot_unregularised`; `result` (the
    last stage's `nlp.Result`, multipliers included, for warm starts); `iterations`
    (all stages); `stages`; `report` (`ConstraintReport`); `solve_seconds` and
    `compile_seconds`; `params`, `spec`.
    """

    params: BipedParams
    spec: GaitSpec
    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    u: np.ndarray
    cot: float
    cot_unregularised: float
    result: nlp.Result
    iterations: int
    stages: tuple
    report: ConstraintReport
    solve_seconds: float = float("nan")
    compile_seconds: float = float("nan")

    @property
    def converged(self) -> bool:
        return bool(self.result.converged)

    @property
    def status(self) -> str:
        return nlp.status_name(self.result.status)

    @property
    def trajectory(self) -> Trajectory:
        return Trajectory(q=jnp.asarray(self.q), dq=jnp.asarray(self.dq), u=jnp.asarray(self.u))

    def message(self) -> str:
        """One readable line: status, and on failure the worst residuals in words."""
        if self.converged:
            return f"converged in {self.iterations} iterations, COT {self.cot:.5f}"
        return (f"{self.status} after {self.iterations} iterations "
                f"(max violation {self.report.max_violation:.2e}): {self.report.describe()}")
