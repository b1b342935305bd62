"""Why a gait solve stalls near feasibility (docs/solver.md, "Near-feasible stalls and the GMRES solve").

Solves the set without the fallback schedule, then, at its final iterate:
the smallest singular values of the constraint Jacobian, the residual's
component along the weakest directions, and the violation after plain
Gauss-Newton steps on the equalities (dense numpy, for diagnosis only).

    python -m benchmarks stall_diagnosis
"""

from __future__ import annotations

import jax
import numpy as np

import jaxbiped  # noqa: F401  (float64)
from jaxbiped import model
from jaxbiped.gait import optimize
from jaxbiped.gait import transcription as tr
from jaxbiped.gait.optimize import Continuation

from ..specs import scaled_spec
from ..tables import fmt, md_table

NAME = "stall_diagnosis"
COMPARES = (
    "A cold gait solve without the fallback schedule, and at its final iterate the "
    "conditioning of the equality Jacobian (smallest singular values, the residual along "
    "the weakest directions) and what plain Gauss-Newton steps on the equalities reach."
)
FULL = {"mass_set": 3, "knots": 60, "gauss_newton_steps": 3}
QUICK = {"mass_set": 3, "knots": 20, "gauss_newton_steps": 1}


def run(mass_set, knots, gauss_newton_steps):
    params = model.paper_params(mass_set)
    spec = scaled_spec(knots)
    sol = optimize(params, spec, continuation=Continuation(fallback_warm_mu=()))
    print(sol.message(), flush=True)
    data = tr.GaitData.make(params, spec)
    z = tr.flatten(sol.trajectory)

    def eq(zz):
        return np.asarray(tr.equality(zz, data, spec))

    def jac(zz):
        return np.asarray(jax.jacfwd(tr.equality)(zz, data, spec))

    c, J = eq(z), jac(z)
    U, S, _ = np.linalg.svd(J, full_matrices=False)
    out = {
        "set": mass_set,
        "knots": knots,
        "status": sol.status,
        "iterations": sol.iterations,
        "cot": sol.cot,
        "equalities": int(c.size),
        "variables": int(z.size),
        "max_abs_equality": float(np.abs(c).max()),
        "smallest_singular_values": S[-5:].tolist(),
        "residual_along_weakest_left_singular_vectors": (U.T @ c)[-5:].tolist(),
        "gauss_newton": [],
    }
    for _ in range(gauss_newton_steps):
        dz = -np.linalg.lstsq(J, c, rcond=None)[0]
        z = z + dz
        c, J = eq(z), jac(z)
        out["gauss_newton"].append(
            {"max_abs_step": float(np.abs(dz).max()), "max_abs_equality": float(np.abs(c).max())}
        )
    return out


def table(res):
    gn = md_table(
        ["Gauss-Newton step", "largest step", "largest equality residual after"],
        [
            (i + 1, fmt(r["max_abs_step"], 2), fmt(r["max_abs_equality"], 2))
            for i, r in enumerate(res["gauss_newton"])
        ],
    )
    return (
        f"Set {res['set']}, N = {res['knots']}, no fallback: {res['status']} after "
        f"{res['iterations']} iterations, COT {fmt(res['cot'], 4)}; {res['equalities']} equalities, "
        f"{res['variables']} variables, max |c| = {fmt(res['max_abs_equality'], 2)}. Smallest "
        f"singular values of dc/dz: {', '.join(fmt(v, 2) for v in res['smallest_singular_values'])}; "
        "the residual along the matching left singular vectors: "
        f"{', '.join(fmt(v, 2) for v in res['residual_along_weakest_left_singular_vectors'])}.\n\n"
        + gn
    )


def headline(res):
    return (
        f"set {res['set']} without fallback: {res['status']} after {res['iterations']} iterations"
    )
