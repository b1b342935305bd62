"""Closed-loop table of a gait against the PFL gain, and the TV-LQR baseline.

For each hold mode: `jaxbiped.studies.closed_loop.gain_study` over the gains
(lambda, simulated COT on the orbit and on the first step from the nominal
state, their ratios to the optimizer's COT, how early the work is done,
pushes at the hip, stance knee and torso), one jitted vmapped call. Then the
paper's TV-LQR baseline walked `--lqr-steps` steps from the gait's initial
state, for a few weightings (the paper gives none): the step in which it
falls, or none. Writes JSON and prints Markdown.

    python benchmarks/gain_table.py [--gait benchmarks/results/jaxbiped_set5/gait.npz]
        [--set 5] [--wn 60:100:10] [--holds still torque] [--out FILE.json] [--lqr-only]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxbiped  # noqa: F401  (float64)
from jaxbiped import model
from jaxbiped import simulate as sim
from jaxbiped.cli import _parse_range
from jaxbiped.control import TVLQR, Reference
from jaxbiped.io import load_gait, machine_info, package_versions
from jaxbiped.studies.closed_loop import gain_study, markdown_table, nominal_work_fraction

HERE = Path(__file__).parent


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
        out.append({"q_weight": w[0], "dq_weight": w[1], "r_weight": w[2], "hold": hold,
                    "steps": steps, "fell_at_step": int(np.argmax(fell)) if fell.any() else None,
                    "touchdown": np.asarray(r.touchdown).tolist(),
                    "duration_s": np.asarray(r.duration).tolist(),
                    "step_length_m": np.asarray(r.step_length).tolist(),
                    "cot": [None if f else float(c) for f, c in zip(fell, np.asarray(r.cot))]})
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--gait", type=Path, default=HERE / "results" / "jaxbiped_set5" / "gait.npz")
    ap.add_argument("--set", type=int, default=5, help="paper mass set of the gait")
    ap.add_argument("--wn", default="60:100:10")
    ap.add_argument("--holds", nargs="+", default=["still", "torque"], choices=["still", "torque"])
    ap.add_argument("--lqr-steps", type=int, default=20)
    ap.add_argument("--lqr-only", action="store_true",
                    help="rerun only the TV-LQR walks; keep the studies already in --out")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "gain_table_set5.json")
    args = ap.parse_args(argv)

    params = model.paper_params(args.set)
    t, traj, cot_opt = load_gait(args.gait)
    if cot_opt is None:
        raise SystemExit(f"{args.gait}: no optimizer COT in the file or its metadata")
    gains = _parse_range(args.wn)
    res = {"benchmark": "gain_table", "date": time.strftime("%Y-%m-%d"),
           "machine": machine_info(),
           "versions": package_versions(), "gait": str(args.gait), "set": args.set,
           "cot_optimized": cot_opt,
           "nominal_early_work_fraction": nominal_work_fraction(t, traj.dq, traj.u, 0.1),
           "studies": {}}
    args.out.parent.mkdir(parents=True, exist_ok=True)

    def save():  # after each part, so a long run keeps what it has
        args.out.write_text(json.dumps(res, indent=2) + "\n")

    if args.lqr_only:  # keep the gain studies of an earlier run
        res["studies"] = json.loads(args.out.read_text())["studies"]
    t0 = time.perf_counter()
    res["lqr"] = lqr_walks(params, t, traj, args.lqr_steps)
    res["lqr_seconds_with_compilation"] = time.perf_counter() - t0
    for r in res["lqr"]:
        f = r["fell_at_step"]
        print(f"TV-LQR Q = diag({r['q_weight']:g}, {r['dq_weight']:g}), R = {r['r_weight']:g}: "
              f"{'fell in step ' + str(f) + ' (0-based)' if f is not None else 'no fall'} in "
              f"{args.lqr_steps} steps; step lengths {np.round(r['step_length_m'][:4], 3).tolist()}")
    save()
    for hold in [] if args.lqr_only else args.holds:
        t0 = time.perf_counter()
        rows = gain_study(params, t, traj.q, traj.dq, traj.u, gains, hold=hold)
        seconds = time.perf_counter() - t0
        res["studies"][hold] = {"rows": rows, "seconds_with_compilation": seconds}
        print(f"hold={hold}: {seconds:.0f} s (one jitted vmapped call over {len(gains)} gains)")
        save()
        print(markdown_table(rows, cot_opt), flush=True)
    print(f"optimizer COT {cot_opt:.5f}; optimizer's work in the first 10 % of T: "
          f"{100 * res['nominal_early_work_fraction']:.0f} %")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
