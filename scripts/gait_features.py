"""Check the paper's qualitative observations on jaxbiped's own optima.

    python scripts/gait_features.py [--set 5] [--knots 60] [--out benchmarks/results/gait_features.json]

Solves the COT optimum (zero-order hold), the u^2 optimum and the
first-order-hold optimum (with the default torque-rate regularisation and
without it) for one mass set, runs `jaxbiped.studies.gait_features` on them,
prints a Markdown table and writes everything as JSON (atomically).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import jaxbiped  # noqa: F401  (float64)
from jaxbiped import model
from jaxbiped.gait import GaitSpec, optimize
from jaxbiped.io import atomic_write_json, package_versions
from jaxbiped.studies import gait_features as gf


def _summary(sol, seconds):
    return {"status": sol.status, "converged": sol.converged, "iterations": sol.iterations,
            "cot": sol.cot, "cot_unregularised": sol.cot_unregularised,
            "max_violation": sol.report.max_violation, "wall_seconds_incl_compile": seconds,
            "torque_total_variation_Nm": gf.roughness(sol),
            "torque_increment_sign_changes": gf.oscillation(sol),
            "spec": sol.spec.options_summary()}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", type=int, default=5)
    ap.add_argument("--knots", type=int, default=60)
    ap.add_argument("--out", default="benchmarks/results/gait_features.json")
    a = ap.parse_args(argv)
    params = model.paper_params(a.set)
    exempt = 5 if a.knots >= 60 else max(1, round(5 * a.knots / 60))
    base = GaitSpec(knots=a.knots, exempt=exempt)
    variants = {
        "cot_zoh": base,
        "u2_zoh": dataclasses.replace(base, cost="u2"),
        "cot_foh": dataclasses.replace(base, scheme="trapezoid_foh"),
        "cot_foh_unregularised": dataclasses.replace(base, scheme="trapezoid_foh",
                                                     torque_rate_weight=0.0),
    }
    sols, summary = {}, {}
    for name, spec in variants.items():
        t0 = time.perf_counter()
        sols[name] = optimize(params, spec)
        summary[name] = _summary(sols[name], time.perf_counter() - t0)
        print(f"{name}: {sols[name].message()}", flush=True)
    feats = gf.gait_features(sols["cot_zoh"], u2=sols["u2_zoh"], foh=sols["cot_foh"])
    feats.append(dataclasses.replace(
        gf.foh_oscillatory(sols["cot_zoh"], sols["cot_foh_unregularised"]),
        claim="first-order hold without regularisation is more oscillatory than zero-order hold"))
    table = gf.markdown(feats)
    print(table)
    atomic_write_json(a.out, {"set": a.set, "knots": a.knots, "solutions": summary,
                              "features": [dataclasses.asdict(f) for f in feats],
                              "markdown": table, "versions": package_versions()})
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
