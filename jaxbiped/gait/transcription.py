"""Direct collocation of one walking step (docs/formulation.md section 2).

The NLP seen by `jaxbiped.nlp.minimize`, as functions of the flat decision
vector z (see `Trajectory` for the order) and the data ``(params, data)``:

    minimise   cost(z)
    subject to eq(z) = 0      dynamics defects, end position, periodicity
               ineq(z) >= 0   clearance, normal force, impact physics, friction
               lower <= z <= upper   (knee limit, torque bounds; else infinite)

Every row of `eq` and `ineq` has a label (`constraint_labels`) so a failed
solve can name its worst residuals in words. Rows are scaled to O(1): forces
by M g, so the solver's feasibility tolerance means the same thing for every
block. Knot-wise terms are vmapped over knots.
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax.flatten_util import ravel_pytree

from .. import model
from ..model import BipedParams
from .spec import GaitSpec, Trajectory


class GaitData(eqx.Module):
    """Traced problem data: physical parameters and the spec's continuous values."""

    params: BipedParams
    duration: jax.Array
    stride: jax.Array
    eps2: jax.Array
    clearance: jax.Array

    @classmethod
    def make(cls, params: BipedParams, spec: GaitSpec, eps2=None):
        return cls(
            params=params,
            duration=jnp.asarray(spec.duration, dtype=float),
            stride=jnp.asarray(spec.stride, dtype=float),
            eps2=jnp.asarray(spec.eps2 if eps2 is None else eps2, dtype=float),
            clearance=jnp.asarray(spec.clearance, dtype=float),
        )


def zero_trajectory(spec: GaitSpec) -> Trajectory:
    n = spec.knots
    return Trajectory(
        q=jnp.zeros((n + 1, 5)), dq=jnp.zeros((n + 1, 5)), u=jnp.zeros((spec.n_inputs, 4))
    )


def _unravel_fn(spec: GaitSpec):
    return ravel_pytree(zero_trajectory(spec))[1]


def flatten(traj: Trajectory) -> jax.Array:
    """Flat decision vector z of a `Trajectory`."""
    return ravel_pytree(traj)[0]


def unflatten(z, spec: GaitSpec) -> Trajectory:
    """`Trajectory` of the flat decision vector z."""
    return _unravel_fn(spec)(z)


def _step(data: GaitData, spec: GaitSpec):
    return data.duration / spec.knots


def _knot_accelerations(traj: Trajectory, p: BipedParams, spec: GaitSpec):
    """q'' at every knot, one factor of D(q) per knot: (prev, cur), each (N+1, 5).

    cur[j] is under the knot's own torque (`_knot_inputs`); prev[j] under
    u_{j-1}, the torque ending interval j-1 under ZOH (prev[0] is a filler).
    Under FOH both are the same array.
    """
    cur_u = _knot_inputs(traj, spec)
    if spec.scheme == "trapezoid_foh":
        us = cur_u[:, None]
    else:
        us = jnp.stack([jnp.concatenate([traj.u[:1], traj.u], axis=0), cur_u], axis=1)
    acc = jax.vmap(model.forward_dynamics_inputs, in_axes=(0, 0, 0, None))(traj.q, traj.dq, us, p)
    return acc[:, 0], acc[:, -1]


def _accelerations(traj: Trajectory, p: BipedParams, spec: GaitSpec, acc=None):
    """f at knots k (with u_k) and k+1 (with u_k, or u_{k+1} for FOH): two (N, 5) arrays."""
    prev, cur = _knot_accelerations(traj, p, spec) if acc is None else acc
    return cur[:-1], (cur if spec.scheme == "trapezoid_foh" else prev)[1:]


def defects(traj: Trajectory, data: GaitData, spec: GaitSpec, acc=None):
    """Integration defects (N, 10): [q residual, dq residual] per interval.

    `acc`: `_knot_accelerations` if already computed."""
    h = _step(data, spec)
    f0, f1 = _accelerations(traj, data.params, spec, acc)
    dq0, dq1 = traj.dq[:-1], traj.dq[1:]
    if spec.scheme == "backward_euler":
        rq = traj.q[1:] - traj.q[:-1] - h * dq1
        rdq = dq1 - dq0 - h * f1
    else:
        rq = traj.q[1:] - traj.q[:-1] - 0.5 * h * (dq0 + dq1)
        rdq = dq1 - dq0 - 0.5 * h * (f0 + f1)
    return jnp.concatenate([rq, rdq], axis=1)


def _knot_inputs(traj: Trajectory, spec: GaitSpec):
    """The torque acting at each knot (N+1, 4): u_k, and u_{N-1} at knot N under ZOH."""
    if spec.scheme == "trapezoid_foh":
        return traj.u
    return jnp.concatenate([traj.u, traj.u[-1:]], axis=0)


def normal_forces(traj: Trajectory, data: GaitData, spec: GaitSpec, acc=None):
    """Stance ground reaction (N+1, 2) in N at every knot.

    `acc`: `_knot_accelerations` if already computed."""
    _, cur = _knot_accelerations(traj, data.params, spec) if acc is None else acc
    return jax.vmap(model.stance_force_from_accelerations, in_axes=(0, 0, 0, None))(
        traj.q, traj.dq, cur, data.params
    )


def foot_heights(traj: Trajectory, data: GaitData):
    """Swing-foot positions (N+1, 2) in m."""
    return jax.vmap(model.swing_foot_position, in_axes=(0, None))(traj.q, data.params)


def _height_lower(spec: GaitSpec, clearance):
    k = np.arange(spec.knots + 1)
    inner = (k >= spec.exempt) & (k <= spec.knots - spec.exempt)
    return jnp.where(jnp.asarray(inner), clearance, 0.0)


def _height_knots(spec: GaitSpec):
    if spec.redundant_constraints:
        return np.arange(spec.knots + 1)
    return np.arange(1, spec.knots)


def _blocks(traj: Trajectory, data: GaitData, spec: GaitSpec):
    """(equality blocks, inequality blocks), each a dict name -> 2-D array of rows."""
    p = data.params
    Mg = p.total_mass * p.g
    d = data.stride
    feet = foot_heights(traj, data)
    imp = model.impact(traj.q[-1], traj.dq[-1], p)
    # the defects and the ground reaction share one factor of D(q) per knot
    acc = _knot_accelerations(traj, p, spec)
    eq = {
        "dynamics defect": defects(traj, data, spec, acc),
        "swing foot at end": (feet[-1] - jnp.stack([d, 0.0 * d]))[None],
        "periodicity": jnp.concatenate([imp.q_plus - traj.q[0], imp.dq_plus - traj.dq[0]])[None],
    }
    if spec.redundant_constraints:
        eq["swing foot at start"] = (feet[0] - jnp.stack([-d, 0.0 * d]))[None]
    hk = _height_knots(spec)
    forces = normal_forces(traj, data, spec, acc)
    ineq = {
        "swing foot clearance": (feet[hk, 1] - _height_lower(spec, data.clearance)[hk])[:, None],
        "stance normal force": (forces[:, 1] / Mg)[:, None],
        "impact": jnp.stack([imp.impulse[1] / (p.total_mass * 1.0), imp.liftoff_velocity[1]])[None],
    }
    if spec.friction is not None:
        mu = spec.friction
        ineq["friction cone"] = (
            jnp.stack([mu * forces[:, 1] - forces[:, 0], mu * forces[:, 1] + forces[:, 0]], axis=1)
            / Mg
        )
    return eq, ineq


def _component_names(name: str, spec: GaitSpec):
    """(row labels, column labels) of a constraint block, for reports."""
    n = spec.knots
    if name == "dynamics defect":
        return [f"interval {k}" for k in range(n)], [f"q{i}" for i in range(1, 6)] + [
            f"dq{i}" for i in range(1, 6)
        ]
    if name in ("swing foot at end", "swing foot at start"):
        return [""], ["x", "y"]
    if name == "periodicity":
        return [""], [f"q{i}" for i in range(1, 6)] + [f"dq{i}" for i in range(1, 6)]
    if name == "swing foot clearance":
        return [f"knot {k}" for k in _height_knots(spec)], ["height"]
    if name == "stance normal force":
        return [f"knot {k}" for k in range(n + 1)], ["F_y/(M g)"]
    if name == "impact":
        return [""], ["normal impulse/M", "lift-off velocity y"]
    if name == "friction cone":
        return [f"knot {k}" for k in range(n + 1)], ["mu F_y - F_x", "mu F_y + F_x"]
    raise KeyError(name)


def _flat(blocks):
    return jnp.concatenate([jnp.ravel(b) for b in blocks.values()])


def constraints(z, data: GaitData, spec: GaitSpec):
    """`(equality(z), inequality(z))` from one evaluation of the shared terms.

    The two kinds of rows share the knot accelerations, the foot positions and
    the impact; handing the solver this pair (`nlp.minimize(constraints=...)`)
    lets it form and differentiate them once instead of twice."""
    eq, ineq = _blocks(unflatten(z, spec), data, spec)
    return _flat(eq), _flat(ineq)


def equality(z, data: GaitData, spec: GaitSpec):
    """Equality constraints (m_eq,), feasible at 0."""
    return _flat(_blocks(unflatten(z, spec), data, spec)[0])


def inequality(z, data: GaitData, spec: GaitSpec):
    """Inequality constraints (m_in,), feasible when >= 0."""
    return _flat(_blocks(unflatten(z, spec), data, spec)[1])


def constraint_labels(spec: GaitSpec, data: GaitData | None = None):
    """Human-readable labels of every row of `equality` and `inequality`."""
    if data is None:
        data = GaitData.make(model.paper_params(5), spec)
    names = {}

    def shapes():
        eq, ineq = _blocks(zero_trajectory(spec), data, spec)
        # dicts would come back with sorted keys; keep the row order of `_flat`
        names["eq"], names["ineq"] = list(eq), list(ineq)
        return list(eq.values()), list(ineq.values())

    eqx.filter_eval_shape(shapes)

    def labels(block_names):
        out = []
        for name in block_names:
            rows, cols = _component_names(name, spec)
            for r in rows:
                for c in cols:
                    out.append(", ".join(s for s in (name, r, c) if s))
        return out

    return labels(names["eq"]), labels(names["ineq"])


def knot_powers(traj: Trajectory, spec: GaitSpec):
    """Actuator powers (P1, P2), each (N, 4) in W, as in paper eqs. 7-8.

    Zero-order hold and backward Euler: P1 = u_k dq_k, P2 = u_k dq_{k+1}. First-order
    hold uses the knot powers u_k dq_k and u_{k+1} dq_{k+1} (docs/formulation.md).
    """
    n = spec.knots
    w = traj.dq[:, :4]
    if spec.scheme == "trapezoid_foh":
        return traj.u[:n] * w[:n], traj.u[1:] * w[1:]
    return traj.u * w[:n], traj.u * w[1:]


def cot(traj: Trajectory, data: GaitData, spec: GaitSpec, eps2=None):
    """Cost of transport: regularised with `eps2` (default data.eps2), or exact if eps2 == 0."""
    p = data.params
    h = _step(data, spec)
    e2 = data.eps2 if eps2 is None else eps2
    P1, P2 = knot_powers(traj, spec)
    energy = jnp.sum(jnp.sqrt(P1**2 + e2) + jnp.sqrt(P2**2 + e2)) * 0.5 * h
    return energy / (p.total_mass * p.g * data.stride)


def cot_unregularised(traj: Trajectory, data: GaitData, spec: GaitSpec):
    """sum |P| h / (M g d) over the same knot powers."""
    p = data.params
    h = _step(data, spec)
    P1, P2 = knot_powers(traj, spec)
    return jnp.sum(jnp.abs(P1) + jnp.abs(P2)) * 0.5 * h / (p.total_mass * p.g * data.stride)


def torque_squared(traj: Trajectory, data: GaitData, spec: GaitSpec):
    """sum u^2 h (N^2 m^2 s), the paper's alternative cost."""
    return jnp.sum(traj.u[: spec.knots] ** 2) * _step(data, spec)


def torque_rate(traj: Trajectory, spec: GaitSpec):
    """sum (u_{k+1} - u_k)^2 (N^2 m^2)."""
    return jnp.sum(jnp.diff(traj.u, axis=0) ** 2)


#: The u^2 cost is divided by this so both costs are O(0.1) for the solver.
U2_SCALE = 1e4


def objective(z, data: GaitData, spec: GaitSpec, weights):
    """The scalar cost minimised, a * u^2 / U2_SCALE + b * COT(eps2) (+ torque-rate term).

    `weights` = (a, b, eps2), traced, so every continuation stage shares one
    compiled solve; (1, 0, .) is the u^2 cost, (0, 1, spec eps2) the COT.
    """
    traj = unflatten(z, spec)
    value = weights[0] * torque_squared(traj, data, spec) / U2_SCALE
    value = value + weights[1] * cot(traj, data, spec, eps2=weights[2])
    if spec.rate_weight > 0:
        value = value + spec.rate_weight * torque_rate(traj, spec)
    return value


def bounds(spec: GaitSpec):
    """(lower, upper) bounds on z, +-inf where there are none."""
    inf = jnp.inf
    lo = zero_trajectory(spec)
    lower = Trajectory(
        q=jnp.full_like(lo.q, -inf), dq=jnp.full_like(lo.dq, -inf), u=jnp.full_like(lo.u, -inf)
    )
    upper = Trajectory(
        q=jnp.full_like(lo.q, inf), dq=jnp.full_like(lo.dq, inf), u=jnp.full_like(lo.u, inf)
    )
    if spec.knee_limit:
        upper = eqx.tree_at(lambda t: t.q, upper, upper.q.at[:, 2:4].set(0.0))
    if spec.torque_bound is not None:
        b = float(spec.torque_bound)
        lower = eqx.tree_at(lambda t: t.u, lower, jnp.full_like(lo.u, -b))
        upper = eqx.tree_at(lambda t: t.u, upper, jnp.full_like(lo.u, b))
    return flatten(lower), flatten(upper)


def max_violation_all(traj: Trajectory, data: GaitData, spec: GaitSpec):
    """Largest violation over every constraint of docs/formulation.md, redundant ones included."""
    full = dataclasses.replace(spec, redundant_constraints=True)
    eq, ineq = _blocks(traj, data, full)
    viol = [jnp.max(jnp.abs(b)) for b in eq.values()]
    viol += [jnp.max(jnp.maximum(-b, 0.0)) for b in ineq.values()]
    lower, upper = bounds(spec)
    z = flatten(traj)
    viol.append(jnp.max(jnp.maximum(lower - z, 0.0)))
    viol.append(jnp.max(jnp.maximum(z - upper, 0.0)))
    return jnp.max(jnp.stack(viol))
