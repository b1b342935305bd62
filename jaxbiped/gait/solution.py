"""`GaitSolution`: an optimized step with its solver status and constraint report."""

from __future__ import annotations

import dataclasses
import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import nlp
from ..model import BipedParams
from . import transcription as tr
from .spec import GaitSpec, Trajectory


@dataclasses.dataclass(frozen=True)
class StageInfo:
    """One continuation stage: cost, eps^2, solver status, iterations, objective,
    and the stage's iteration table (`nlp.IterationHistory.to_dict`) when the
    solve recorded one (`SolverOptions.history` > 0), else None."""

    cost: str
    eps2: float
    status: str
    iterations: int
    objective: float
    history: dict | None = dataclasses.field(default=None, repr=False, compare=False)

    def to_dict(self) -> dict:
        """Plain values for JSON (the history's arrays as lists, when recorded)."""
        out = {
            f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "history"
        }
        if self.history is not None:
            out["history"] = {k: np.asarray(v).tolist() for k, v in self.history.items()}
        return out


@dataclasses.dataclass(frozen=True)
class ConstraintReport:
    """How well the solution meets the spec (all constraints, redundant ones included).

    Attributes:
        max_violation: scaled units (forces / M g, metres, rad, rad/s).
        min_clearance: m, swing-foot height minus the required one, minimum
            over knots 1..N-1.
        min_normal_force: N.
        periodicity_error: max abs over q, dq.
        normal_impulse: N s.
        liftoff_velocity: m/s, vertical.
        worst: the five largest violations as (label, value).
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


@functools.lru_cache(maxsize=16)
def _labels(spec: GaitSpec) -> tuple:
    """Labels of `_report_numbers`' violations (they depend on the spec only)."""
    full = dataclasses.replace(spec, redundant_constraints=True)
    eq_labels, in_labels = tr.constraint_labels(full)
    zero = tr.zero_trajectory(spec)
    bound_labels = [
        f"bound, {name}[{r}, {c}]"
        for name in ("q", "dq", "u")
        for r in range(getattr(zero, name).shape[0])
        for c in range(getattr(zero, name).shape[1])
    ]
    return tuple(eq_labels + in_labels + bound_labels)


def _numbers(traj: Trajectory, data, spec: GaitSpec):
    """Every violation (all constraints, redundant ones included, then the
    bounds), foot heights, required heights, normal forces, the impact.
    Compiled (`_report_numbers`, `solution_numbers`): evaluated op by op, this
    took ~0.23 s per solution."""
    from .. import model

    full = dataclasses.replace(spec, redundant_constraints=True)
    z = tr.flatten(traj)
    eq, ineq = tr.constraints(z, data, full)
    lower, upper = tr.bounds(spec)
    bound = jnp.maximum(jnp.maximum(lower - z, z - upper), 0.0)
    viol = jnp.concatenate([jnp.abs(eq), jnp.maximum(-ineq, 0.0), bound])
    imp = model.impact(traj.q[-1], traj.dq[-1], data.params)
    periodic = jnp.concatenate([imp.q_plus - traj.q[0], imp.dq_plus - traj.dq[0]])
    return dict(
        viol=viol,
        feet=tr.foot_heights(traj, data),
        lower=tr._height_lower(spec, data.clearance),
        forces=tr.normal_forces(traj, data, spec),
        periodic=periodic,
        impulse=imp.impulse[1],
        liftoff=imp.liftoff_velocity[1],
    )


_report_numbers = eqx.filter_jit(_numbers)


@eqx.filter_jit
def solution_numbers(z, data, spec: GaitSpec) -> dict:
    """Everything a `GaitSolution` reports about the flat decision vector `z`,
    in one compiled call: `_numbers`, the trajectory (`q`, `dq`, `u`), knot
    times `t` and both COTs. (Op by op, the trajectory and the COTs alone took
    about 4 ms, as much as a tenth of a warm re-solve.)"""
    traj = tr.unflatten(z, spec)
    return dict(
        _numbers(traj, data, spec),
        q=traj.q,
        dq=traj.dq,
        u=traj.u,
        t=traj.times(data.duration),
        cot=tr.cot(traj, data, spec),
        cot_unregularised=tr.cot_unregularised(traj, data, spec),
    )


def constraint_report(traj: Trajectory, data, spec: GaitSpec, result=None) -> ConstraintReport:
    """The `ConstraintReport` of `traj` (`result` is not used)."""
    return report_from_numbers(_report_numbers(traj, data, spec), spec)


def report_from_numbers(numbers: dict, spec: GaitSpec) -> ConstraintReport:
    """The `ConstraintReport` of `_numbers`' (or `solution_numbers`') output."""
    r = {k: np.asarray(v) for k, v in numbers.items()}
    labels, viol = _labels(spec), r["viol"]
    order = np.argsort(-viol)[:5]
    return ConstraintReport(
        max_violation=float(viol.max()),
        min_clearance=float(np.min(r["feet"][1:-1, 1] - r["lower"][1:-1])),
        min_normal_force=float(r["forces"][:, 1].min()),
        periodicity_error=float(np.abs(r["periodic"]).max()),
        normal_impulse=float(r["impulse"]),
        liftoff_velocity=float(r["liftoff"]),
        worst=tuple((labels[i], float(viol[i])) for i in order),
    )


@dataclasses.dataclass(frozen=True)
class GaitSolution:
    """An optimized walking step.

    Attributes:
        t: (N+1,) s.
        q, dq: (N+1, 5) rad and rad/s.
        u: (N, 4) N m.
        cot: regularised, the optimized value.
        cot_unregularised: the COT without the regularisation.
        result: the last stage's `nlp.Result`, multipliers included, for warm starts.
        iterations: all stages.
        stages: one `StageInfo` per stage solve.
        report: `ConstraintReport`.
        solve_seconds, compile_seconds: wall times.
        params, spec: the problem solved.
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

    def on_host(self) -> GaitSolution:
        """This solution with NumPy leaves: values that pickle, no device arrays
        (what a task sent to another process carries)."""
        host = functools.partial(jax.tree_util.tree_map, np.asarray)
        return dataclasses.replace(self, params=host(self.params), result=host(self.result))

    def message(self) -> str:
        """One readable line: status, and on failure the worst residuals in words."""
        if self.converged:
            return f"converged in {self.iterations} iterations, COT {self.cot:.5f}"
        return (
            f"{self.status} after {self.iterations} iterations "
            f"(max violation {self.report.max_violation:.2e}): {self.report.describe()}"
        )
