"""Check the paper's qualitative observations on jaxbiped's own optima.

Solves the COT optimum (zero-order hold), the u^2 optimum and the
first-order-hold optimum (with the default torque-rate regularisation and
without it) for one mass set and runs `jaxbiped.studies.gait_features` on them.

    python -m benchmarks gait_features
"""

from __future__ import annotations

import dataclasses
import time

import jaxbiped  # noqa: F401  (float64)
from jaxbiped import model
from jaxbiped.gait import GaitSpec, optimize
from jaxbiped.studies import gait_features as gf

from ..tables import fmt, md_table

NAME = "gait_features"
COMPARES = (
    "The paper's qualitative observations (clearance grazing, COM path, toe-off "
    "velocities, hip torque, u^2 against COT cost, first- against zero-order hold) checked "
    "on jaxbiped's own optima of one mass set."
)
FULL = {"mass_set": 5, "knots": 60}
QUICK = {"mass_set": 5, "knots": 20}


def _summary(sol, seconds):
    return {
        "status": sol.status,
        "converged": sol.converged,
        "iterations": sol.iterations,
        "cot": sol.cot,
        "cot_unregularised": sol.cot_unregularised,
        "max_violation": sol.report.max_violation,
        "wall_seconds_incl_compile": seconds,
        "torque_total_variation_Nm": gf.roughness(sol),
        "torque_increment_sign_changes": gf.oscillation(sol),
        "spec": sol.spec.options_summary(),
    }


def run(mass_set, knots):
    params = model.paper_params(mass_set)
    exempt = 5 if knots >= 60 else max(1, round(5 * knots / 60))
    base = GaitSpec(knots=knots, exempt=exempt)
    variants = {
        "cot_zoh": base,
        "u2_zoh": dataclasses.replace(base, cost="u2"),
        "cot_foh": dataclasses.replace(base, scheme="trapezoid_foh"),
        "cot_foh_unregularised": dataclasses.replace(
            base, scheme="trapezoid_foh", torque_rate_weight=0.0
        ),
    }
    sols, summary = {}, {}
    for name, spec in variants.items():
        t0 = time.perf_counter()
        sols[name] = optimize(params, spec)
        summary[name] = _summary(sols[name], time.perf_counter() - t0)
        print(f"{name}: {sols[name].message()}", flush=True)
    feats = gf.gait_features(sols["cot_zoh"], u2=sols["u2_zoh"], foh=sols["cot_foh"])
    feats.append(
        dataclasses.replace(
            gf.foh_oscillatory(sols["cot_zoh"], sols["cot_foh_unregularised"]),
            claim="first-order hold without regularisation is more oscillatory than zero-order hold",
        )
    )
    return {
        "set": mass_set,
        "knots": knots,
        "solutions": summary,
        "features": [dataclasses.asdict(f) for f in feats],
    }


def table(res):
    sol = md_table(
        [
            "optimum",
            "status",
            "iterations",
            "COT",
            "torque total variation (N m)",
            "torque increment sign changes",
        ],
        [
            (
                name,
                r["status"],
                r["iterations"],
                fmt(r["cot"], 4),
                fmt(r["torque_total_variation_Nm"]),
                r["torque_increment_sign_changes"],
            )
            for name, r in res["solutions"].items()
        ],
    )
    feats = md_table(
        ["paper's observation", "result", "evidence"],
        [
            (f["claim"], "found" if f["found"] else "not found", f["evidence"])
            for f in res["features"]
        ],
    )
    return f"Paper set {res['set']}, N = {res['knots']}.\n\n{sol}\n\n{feats}"


def headline(res):
    n = sum(f["found"] for f in res["features"])
    return f"{n} of {len(res['features'])} of the paper's observations found on our set-{res['set']} optima"
