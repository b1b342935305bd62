"""Experiment: solve the gait NLP in scaled torques, z = D y with D = s on the
torques and 1 on the angles and velocities. Not a feature (yet).

The gait optimum's torques reach several hundred N m where the angles are of
order 1 rad, and the variables are unscaled (as in IPOPT's default). This
script replaces the stage solve of `optimize` by one that hands the solver
y = z / D (bounds, start and bound multipliers transformed to match, the
result transformed back), for each scale `s` in `--scales`, and runs with
the same defaults otherwise:

- the cold solves of paper sets 1-5 (N = 60): status, iterations, COT;
- set 5's warm re-solve with the torso 0.5 kg heavier, from that scale's
  own set-5 optimum, one stage from barrier 1e-5, 1e-6 and 1e-8, no
  fallback (as `warm_barrier.py`).

Scale 1 runs the unmodified solve. Each other scale compiles its own
program (about 25 s on a 2-core CPU). Writes
`benchmarks/results/torque_scaling.json` and prints a table.

    python benchmarks/torque_scaling.py [--scales 1 3 10] [--out FILE]
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import jaxbiped as jb  # noqa: E402
from jaxbiped import io, nlp  # noqa: E402
from jaxbiped.gait import transcription as tr  # noqa: E402
from jaxbiped.gait.optimize import WARM_RESOLVE  # noqa: E402

om = importlib.import_module("jaxbiped.gait.optimize")  # the module, not the function
RESULTS = ROOT / "benchmarks" / "results"
TORSO = np.array([0, 0, 0, 0, 0.5])


def scaled_stage_solve(spec, s):
    """A drop-in for `optimize`'s compiled stage solve, working in y = z / D."""
    zero = tr.zero_trajectory(spec)
    D = tr.flatten(jb.Trajectory(q=jnp.ones_like(zero.q), dq=jnp.ones_like(zero.dq),
                                 u=jnp.full_like(zero.u, s)))

    def solve_stage(params, spec, z0, weights, options, multipliers, mu_init, bound_push):
        key = om._static_key(spec)
        _, fun, _, _ = om._problem(key)
        cons = om._constraints(key)
        lower, upper = tr.bounds(spec)
        data = tr.GaitData.make(params, spec)
        # d/dy = D d/dz: bound multipliers scale with D, the others do not
        m0 = dataclasses.replace(multipliers, lower=multipliers.lower * D,
                                 upper=multipliers.upper * D)
        r = nlp.minimize(lambda y, d, w: fun(D * y, d, w), z0 / D,
                         constraints=lambda y, d, w: cons(D * y, d, w),
                         lower=lower / D, upper=upper / D, args=(data, weights),
                         options=options, init_multipliers=m0, mu_init=mu_init,
                         bound_push=bound_push)
        m = r.multipliers
        return dataclasses.replace(
            r, x=D * r.x,
            multipliers=dataclasses.replace(m, lower=m.lower / D, upper=m.upper / D))

    return jax.jit(solve_stage, static_argnames=("options",))


def run_scale(s, spec):
    unscaled = om._solve_stage_jit
    if s != 1.0:
        om._solve_stage_jit = scaled_stage_solve(spec, s)
        om._COMPILED.clear()
    try:
        cold = {}
        for k in (1, 2, 3, 4, 5):
            t0 = time.perf_counter()
            sol = jb.optimize(jb.paper_params(k), spec)
            cold[k] = sol
            print(f"  scale {s:g}, set {k}: {sol.message()} ({time.perf_counter() - t0:.1f} s)",
                  flush=True)
        anchor = cold[5]
        heavier = jb.from_masses(np.asarray(anchor.params.masses) + TORSO)
        torso = []
        for mu0 in (1e-5, 1e-6, 1e-8):
            cont = dataclasses.replace(WARM_RESOLVE, warm_mu=mu0, fallback_warm_mu=())
            r = jb.optimize(heavier, spec, init=anchor, continuation=cont)
            torso.append(dict(mu0=mu0, status=r.status, iterations=r.iterations, cot=r.cot,
                              solve_seconds=r.solve_seconds))
            print(f"  scale {s:g}, torso +0.5 kg from {mu0:g}: {r.status}, {r.iterations} it, "
                  f"COT {r.cot:.5f}", flush=True)
    finally:
        om._solve_stage_jit = unscaled
        om._COMPILED.clear()
    return dict(scale=s,
                cold={str(k): dict(status=v.status, iterations=v.iterations, cot=v.cot,
                                   compile_seconds=v.compile_seconds, solve_seconds=v.solve_seconds)
                      for k, v in cold.items()},
                torso=torso)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scales", type=float, nargs="+", default=[1.0, 3.0, 10.0])
    ap.add_argument("--out", type=Path, default=RESULTS / "torque_scaling.json")
    args = ap.parse_args(argv)
    if any(not s > 0 for s in args.scales):
        raise SystemExit("--scales must be > 0")
    jb.enable_compilation_cache()
    spec = jb.GaitSpec()
    rows = [run_scale(s, spec) for s in args.scales]
    report = dict(benchmark="torque_scaling", spec=spec.options_summary(), rows=rows,
                  machine=io.machine_info(), versions=io.package_versions(),
                  date=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    io.atomic_write_json(args.out, report)
    print("\nscale | cold: iterations / COT, sets 1-5 | torso re-solve iterations from 1e-5, 1e-6, 1e-8")
    for r in rows:
        cold = "  ".join(f"{c['iterations']}/{c['cot']:.4f}" + ("" if c["status"] == "converged"
                                                                else f" ({c['status']})")
                         for c in r["cold"].values())
        torso = ", ".join(f"{t['iterations']}" + ("" if t["status"] == "converged" else "*")
                          for t in r["torso"])
        print(f"{r['scale']:>5g} | {cold} | {torso}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
