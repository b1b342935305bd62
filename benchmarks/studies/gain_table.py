"""Closed-loop table of a gait against the PFL gain, and the TV-LQR baseline.

jaxbiped's own optimum of the mass set is solved first. For each hold mode:
`jaxbiped.studies.closed_loop.gain_study` over the gains (lambda, simulated
COT on the orbit and on the first step from the nominal state, their ratios
to the optimizer's COT, how early the work is done, pushes at the hip,
stance knee and torso), one jitted vmapped call. Then the paper's TV-LQR
baseline walked `lqr_steps` steps from the gait's initial state, for a few
weightings (the paper gives none): the step in which it falls, or none.

    python -m benchmarks gain_table
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxbiped  # noqa: F401  (float64)
from jaxbiped import model
from jaxbiped import simulate as sim
from jaxbiped.control import TVLQR, Reference
from jaxbiped.gait import optimize
from jaxbiped.studies.closed_loop import (
    gain_study,
    markdown_table,
    nominal_work_fraction,
)

from ..specs import scaled_spec
from ..tables import md_table

NAME = "gain_table"
COMPARES = (
    "jaxbiped's own set-5 optimum in closed loop against the PFL gain wn: the Poincare "
    "map's largest eigenvalue at the fixed point, the simulated COT, how early the work is "
    "done, and 10 N s pushes at the hip, stance knee and torso; then the paper's TV-LQR "
    "baseline walked from the gait's initial state for four weightings."
)
FULL = {
    "mass_set": 5,
    "knots": 60,
    "gains": [60.0, 70.0, 80.0, 90.0, 100.0],
    "holds": ["still"],
    "lqr_steps": 20,
}
QUICK = {"mass_set": 5, "knots": 20, "gains": [80.0], "holds": ["still"], "lqr_steps": 2}


#: (q weight, dq weight, r weight) of Q = diag(q (x5), dq (x5)), R = r I; the paper gives none.
LQR_WEIGHTS = ((100.0, 1.0, 0.01), (1.0, 1.0, 1.0), (1e4, 100.0, 0.01), (100.0, 1.0, 1.0))


def lqr_walks(params, t, traj, steps, weights=LQR_WEIGHTS, hold="still"):
    """TV-LQR walks from the gait's initial state, one per weight triple: per-step records."""
    ref = Reference(t=jnp.asarray(t), q=traj.q, dq=traj.dq, u=traj.u, hold=hold)
    x0 = jnp.concatenate([jnp.asarray(traj.q[0]), jnp.asarray(traj.dq[0])])

    @jax.jit  # weights traced: one compilation for all of them
    def run(w):
        ctrl = TVLQR.build(ref, params, q_weight=w[0], dq_weight=w[1], r_weight=w[2])
        return sim.walk(params, ctrl, x0, ref.t, steps)

    out = []
    for w in weights:
        r = run(jnp.asarray(w))
        fell = np.asarray(r.fell)
        out.append(
            {
                "q_weight": w[0],
                "dq_weight": w[1],
                "r_weight": w[2],
                "hold": hold,
                "steps": steps,
                "fell_at_step": int(np.argmax(fell)) if fell.any() else None,
                "touchdown": np.asarray(r.touchdown).tolist(),
                "duration_s": np.asarray(r.duration).tolist(),
                "step_length_m": np.asarray(r.step_length).tolist(),
                "cot": [
                    None if f else float(c) for f, c in zip(fell, np.asarray(r.cot), strict=False)
                ],
            }
        )
    return out


def run(mass_set, knots, gains, holds, lqr_steps):
    params = model.paper_params(mass_set)
    spec = scaled_spec(knots)
    sol = optimize(params, spec)
    if not sol.converged:
        raise RuntimeError(f"gait optimization failed: {sol.message()}")
    t, traj, cot_opt = np.asarray(sol.t), sol.trajectory, float(sol.cot)
    res = {
        "gait": f"jaxbiped.gait.optimize, paper set {mass_set}, N = {knots}",
        "set": mass_set,
        "cot_optimized": cot_opt,
        "nominal_early_work_fraction": nominal_work_fraction(t, traj.dq, traj.u, 0.1),
        "studies": {},
    }
    t0 = time.perf_counter()
    res["lqr"] = lqr_walks(params, t, traj, lqr_steps)
    res["lqr_seconds_with_compilation"] = time.perf_counter() - t0
    for hold in holds:
        t0 = time.perf_counter()
        rows = gain_study(params, t, traj.q, traj.dq, traj.u, jnp.asarray(gains), hold=hold)
        res["studies"][hold] = {"rows": rows, "seconds_with_compilation": time.perf_counter() - t0}
        print(markdown_table(rows, cot_opt), flush=True)
    return res


def table(res):
    out = [
        f"Gait: {res['gait']}, optimizer COT {res['cot_optimized']:.5f}; the optimizer's own "
        f"trajectory does {100 * res['nominal_early_work_fraction']:.0f} % of its work in the "
        "first 10 % of T."
    ]
    for _hold, st in res["studies"].items():
        out.append(markdown_table(st["rows"], res["cot_optimized"]).rstrip())
    rows = [
        (
            f"{r['q_weight']:g}",
            f"{r['dq_weight']:g}",
            f"{r['r_weight']:g}",
            "no fall"
            if r["fell_at_step"] is None
            else f"fell in step {r['fell_at_step']} (from 0)",
            ", ".join(f"{v:.3f}" for v in r["step_length_m"][:6]),
        )
        for r in res["lqr"]
    ]
    out.append(
        f"TV-LQR, Q = diag(q (x5), dq (x5)), R = r I, walked {res['lqr'][0]['steps']} steps:\n\n"
        + md_table(["q", "dq", "r", "outcome", "step lengths (m), steps 0-5"], rows)
    )
    return "\n\n".join(out)


def headline(res):
    rows = next(iter(res["studies"].values()))["rows"]
    lam = [r["lambda"] for r in rows]
    return (
        f"PFL on jaxbiped's set-5 optimum: lambda {min(lam):.2f}-{max(lam):.2f} over "
        f"wn {rows[0]['wn']:g}-{rows[-1]['wn']:g}"
    )
