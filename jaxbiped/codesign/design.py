"""The co-design variables and their metrics with first derivatives.

A design is d = (femur mass, tibia mass, wn) in (kg, kg, rad/s). Both femurs
weigh d[0], both tibias d[1], and the torso takes the rest of the total mass
(70 kg by default). For a design, `design_metrics`:

1. re-solves the gait NLP at the design's masses from a nearby optimum
   (one warm stage, `gait.optimize.solve_stage`) and takes the optimum's
   sensitivity dz*/dm from the solver's implicit layer (KKT sensitivities);
2. builds the PFL closed loop on that gait and computes lambda and the
   simulated COT at the Poincare fixed point (`closed_loop_metrics`), with
   their derivatives in all three design variables: the gait enters through
   z* + dz*/dm (m - m0), so the masses act on the plant *and* the reference.

Derivatives with respect to wn are at a fixed gait (the gait does not
depend on wn).
"""

from __future__ import annotations

import functools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import nlp
from ..control import PFL, Reference
from ..gait import transcription as tr
from ..gait.continuation import Continuation
from ..gait.optimize import solver_options
from ..gait.solution import GaitSolution
from ..gait.spec import GaitSpec
from ..model import from_masses
from ..simulate import SimOptions
from .closed_loop import ClosedLoopMetrics, closed_loop_metrics
from .gradients import warm_solve

DESIGN_NAMES = ("femur_mass", "tibia_mass", "wn")


class DesignBounds(eqx.Module):
    """Feasible designs: every link mass >= `min_link_mass` kg (the torso's
    included, so femur + tibia <= (total - min) / 2), `wn_min` <= wn <= `wn_max`
    rad/s, torso = `total_mass` - 2 femur - 2 tibia."""

    total_mass: float = eqx.field(default=70.0, static=True)
    min_link_mass: float = eqx.field(default=1.0, static=True)
    wn_min: float = eqx.field(default=40.0, static=True)
    wn_max: float = eqx.field(default=150.0, static=True)

    def __check_init__(self):
        if not self.min_link_mass > 0:
            raise ValueError(f"DesignBounds.min_link_mass must be > 0, got {self.min_link_mass}")
        if not self.total_mass > 5 * self.min_link_mass:
            raise ValueError(
                f"DesignBounds.total_mass must exceed 5 min_link_mass, got {self.total_mass}"
            )
        if not 0 < self.wn_min < self.wn_max:
            raise ValueError(
                f"DesignBounds needs 0 < wn_min < wn_max, got {self.wn_min}, {self.wn_max}"
            )

    def masses(self, design):
        """Five link masses (5,) kg of a design (3,) (traceable)."""
        mf, mt = design[0], design[1]
        return jnp.stack([mf, mf, mt, mt, self.total_mass - 2 * mf - 2 * mt])

    def check(self, design):
        """Raise `ValueError` naming the offending field of a concrete design."""
        d = np.asarray(design, float)
        if d.shape != (3,):
            raise ValueError(
                f"design must have shape (3,) (femur_mass, tibia_mass, wn), got {d.shape}"
            )
        if not np.all(np.isfinite(d)):
            raise ValueError(f"design must be finite, got {d.tolist()}")
        lo = self.min_link_mass
        for i, name in enumerate(DESIGN_NAMES[:2]):
            if d[i] < lo:
                raise ValueError(f"{name} must be >= {lo} kg, got {d[i]}")
        torso = self.total_mass - 2 * d[0] - 2 * d[1]
        if torso < lo:
            raise ValueError(
                f"torso mass (total - 2 femur - 2 tibia) must be >= {lo} kg, got {torso}"
            )
        if not self.wn_min <= d[2] <= self.wn_max:
            raise ValueError(f"wn must be in [{self.wn_min}, {self.wn_max}] rad/s, got {d[2]}")
        return d

    def project(self, design):
        """Euclidean projection of a design (3,) onto the feasible set (numpy)."""
        d = np.asarray(design, float).copy()
        lo, cap = self.min_link_mass, (self.total_mass - self.min_link_mass) / 2
        d[2] = np.clip(d[2], self.wn_min, self.wn_max)
        m = np.maximum(d[:2], lo)
        if m.sum() > cap:  # onto the face mf + mt = cap, one coordinate maybe at lo
            m = d[:2] - (d[:2].sum() - cap) / 2
            if m.min() < lo:
                m = np.where(m == m.min(), lo, cap - lo)
        d[:2] = m
        return d

    def scale(self):
        """Widths of the box (femur, tibia, wn), for scale-free steps."""
        cap = (self.total_mass - self.min_link_mass) / 2
        w = cap - 2 * self.min_link_mass
        return np.array([w, w, self.wn_max - self.wn_min])


class GaitState(eqx.Module):
    """A converged gait optimum to warm-start from: flat decision vector `z`,
    `multipliers`, the `spec` and the time grid `t` (N+1,)."""

    z: jax.Array
    multipliers: nlp.Multipliers
    t: jax.Array
    spec: GaitSpec = eqx.field(static=True)

    @classmethod
    def from_solution(cls, sol: GaitSolution) -> GaitState:
        if not isinstance(sol, GaitSolution):
            raise ValueError(f"warm must be a GaitSolution or GaitState, got {type(sol).__name__}")
        return cls(
            z=tr.flatten(sol.trajectory),
            multipliers=sol.result.multipliers,
            t=jnp.asarray(sol.t, float),
            spec=sol.spec,
        )


class DesignMetrics(eqx.Module):
    """Metrics of one design with their gradients (3,) in (femur, tibia, wn).

    Attributes:
        design: (3,) femur kg, tibia kg, wn rad/s.
        masses: (5,) kg.
        cot_opt, grad_cot_opt: optimal (regularised) COT of the re-solved gait
            and its gradient.
        lam, grad_lam: the spectral radius and its gradient.
        cot_sim, grad_cot_sim: the simulated COT and its gradient.
        closed_loop: `ClosedLoopMetrics`.
        gait: `GaitState` of the re-solve (the next warm start).
        gait_converged, gait_iterations: the re-solve's outcome.
    """

    design: jax.Array
    masses: jax.Array
    cot_opt: jax.Array
    grad_cot_opt: jax.Array
    lam: jax.Array
    grad_lam: jax.Array
    cot_sim: jax.Array
    grad_cot_sim: jax.Array
    closed_loop: ClosedLoopMetrics
    gait: GaitState
    gait_converged: jax.Array
    gait_iterations: jax.Array

    @property
    def converged(self) -> bool:
        return bool(self.gait_converged) and bool(self.closed_loop.converged)


@functools.partial(jax.jit, static_argnames=("spec", "options", "warm_mu", "bounds"))
def _gait_sensitivity(design, z0, mult, *, spec, options, warm_mu, bounds):
    """Re-solved optimum z* and d(z*, COT*)/d(femur, tibia) (n, 2), (2,)."""

    def f(mm):
        fun, res = warm_solve(
            bounds.masses(jnp.concatenate([mm, design[2:]])),
            z0,
            mult,
            spec=spec,
            options=options,
            warm_mu=warm_mu,
        )
        return (res.x, fun), res

    (dz, dcot), res = jax.jacfwd(f, has_aux=True)(design[:2])
    return res, dz, dcot


@functools.partial(jax.jit, static_argnames=("spec", "bounds", "warmup_steps", "sim_options"))
def _closed_loop(design, z, dz, t, x_guess, *, spec, bounds, warmup_steps, sim_options):
    d0 = jax.lax.stop_gradient(design)

    def f(d):
        traj = tr.unflatten(z + dz @ (d[:2] - d0[:2]), spec)
        ref = Reference(t=t, q=traj.q, dq=traj.dq, u=traj.u[: spec.knots])
        m = closed_loop_metrics(
            from_masses(bounds.masses(d)),
            PFL(ref, d[2]),
            x_guess,
            t,
            warmup_steps=warmup_steps,
            options=sim_options,
        )
        return jnp.stack([m.lam, m.cot]), m

    jac, m = jax.jacfwd(f, has_aux=True)(design)
    return m, jac


def design_metrics(
    design,
    warm,
    *,
    x_guess=None,
    bounds: DesignBounds = DesignBounds(),
    warmup_steps: int = 0,
    options: nlp.SolverOptions | None = None,
    warm_mu: float = Continuation().warm_mu,
    sim_options: SimOptions = SimOptions(),
) -> DesignMetrics:
    """Metrics of `design` (3,) = (femur kg, tibia kg, wn rad/s) and their gradients.

    `warm`: a nearby converged `GaitSolution` or `GaitState` (its spec is used);
    `x_guess` (10,): start of the fixed-point solve (default: the re-solved
    gait's first state, i.e. the nominal orbit); `warmup_steps`: walk first
    (to find an attracting orbit instead); `options`: gait solver options.
    Raises `ValueError` for an infeasible design (naming the field).
    """
    d = jnp.asarray(bounds.check(design), float)
    state = warm if isinstance(warm, GaitState) else GaitState.from_solution(warm)
    spec = state.spec
    options = solver_options(spec) if options is None else options
    res, dz, dcot = _gait_sensitivity(
        d,
        state.z,
        state.multipliers,
        spec=spec,
        options=options,
        warm_mu=float(warm_mu),
        bounds=bounds,
    )
    traj = tr.unflatten(res.x, spec)
    x0 = (
        jnp.concatenate([traj.q[0], traj.dq[0]]) if x_guess is None else jnp.asarray(x_guess, float)
    )
    m, jac = _closed_loop(
        d,
        res.x,
        dz,
        state.t,
        x0,
        spec=spec,
        bounds=bounds,
        warmup_steps=warmup_steps,
        sim_options=sim_options,
    )
    gait = GaitState(z=res.x, multipliers=res.multipliers, t=state.t, spec=spec)
    return DesignMetrics(
        design=d,
        masses=bounds.masses(d),
        cot_opt=res.fun,
        grad_cot_opt=jnp.concatenate([dcot, jnp.zeros(1)]),
        lam=m.lam,
        grad_lam=jac[0],
        cot_sim=m.cot,
        grad_cot_sim=jac[1],
        closed_loop=m,
        gait=gait,
        gait_converged=res.converged,
        gait_iterations=res.iterations,
    )
