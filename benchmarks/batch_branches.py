"""A vmapped batch with `any_cond` as it is and as it was before session 12.

Until session 12 `nlp._batching.any_cond` had no optimization barrier, and
XLA hoisted its branch out of its at-most-once loop in batched programs:
every line-search backtracking trial of a vmapped solve ran a KKT solve
(docs/design.md, "Sweeps"). This script runs the same vmapped batch of
`--points` sweep points both ways, each in a fresh process (JAX caches the
traced inner solve, so a patch would not take in a process that has traced
it): the current `any_cond`, then the old one patched into the
interior-point loop before anything is traced. Both compile times are
reported. The points are
`sweep_throughput.py`'s mass grid, warm-started from the set-5 optimum with
`WARM_RESOLVE` (barrier 1e-8), at N = 60 with 5 exempt knots.

Statuses, iterations per point, COTs and solve times go to
`benchmarks/results/batch_branches.json`. There is no IPOPT column: the
comparison is between two builds of the same solver, and
`sweep_throughput.py` runs the batch against IPOPT.

    python benchmarks/batch_branches.py [--points 0 1 2 5 6 14 21 29]
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import jax.numpy as jnp  # noqa: E402
from jax import lax  # noqa: E402

import jaxbiped as jb  # noqa: E402
from benchmarks.sweep_throughput import mass_grid  # noqa: E402
from jaxbiped import io  # noqa: E402
from jaxbiped.gait.optimize import WARM_RESOLVE  # noqa: E402
from jaxbiped.nlp import interior_point  # noqa: E402


def any_cond_without_barrier(pred, true_fn, false_fn, *operands):
    """`any_cond` before session 12: its body reads only loop-invariant values."""
    other = false_fn(*operands)

    def body(carry):
        return jnp.asarray(False), true_fn(*operands)

    return lax.while_loop(lambda c: c[0], body, (jnp.asarray(pred), other))[1]


def child(variant, points):
    """In the subprocess: solve the anchor and the batch with `variant`'s `any_cond`."""
    if variant == "no_barrier":
        interior_point.any_cond = any_cond_without_barrier
    masses = mass_grid(32)[points]
    spec = jb.GaitSpec(knots=60, exempt=5)
    anchor = jb.optimize(jb.paper_params(5), spec)
    sw = jb.sweep_gaits(masses, spec, init=anchor, continuation=WARM_RESOLVE, progress=False)
    return dict(variant=variant, anchor=dict(status=anchor.status, iterations=anchor.iterations,
                                             cot=anchor.cot),
                statuses=list(sw.status), iterations=sw.iterations.tolist(),
                attempts=sw.attempts.tolist(), cot=sw.cot.tolist(), solve_seconds=sw.wall_seconds,
                compile_seconds=sw.compile_seconds)


def run(variant, points):
    proc = subprocess.run([sys.executable, __file__, "--child", variant, "--points",
                           *map(str, points)], capture_output=True, text=True, cwd=ROOT)
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")), None)
    if line is None:
        raise SystemExit(f"{variant}: the child process failed:\n{proc.stderr[-2000:]}")
    return json.loads(line[len("RESULT "):])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, nargs="+", default=[0, 1, 2, 5, 6, 14, 21, 29],
                    help="indices into sweep_throughput.py's 32-point grid")
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "batch_branches.json")
    ap.add_argument("--child", choices=("barrier", "no_barrier"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    grid = mass_grid(32)
    if not args.points or min(args.points) < 0 or max(args.points) >= len(grid):
        raise SystemExit(f"--points must be indices in 0..{len(grid) - 1}")
    if args.child is not None:
        print("RESULT " + json.dumps(child(args.child, args.points)))
        return
    masses = grid[args.points]
    spec = jb.GaitSpec(knots=60, exempt=5)
    results = []
    for v in ("barrier", "no_barrier"):
        results.append(run(v, args.points))
        print(f"{v}: done", flush=True)
    same = all(a == b for a, b in zip(results[0]["iterations"], results[1]["iterations"]))
    report = dict(points=args.points, masses=masses.tolist(), knots=spec.knots,
                  warm_mu=WARM_RESOLVE.warm_mu, results=results, same_iterations=same,
                  max_cot_difference=float(np.max(np.abs(np.subtract(results[0]["cot"],
                                                                     results[1]["cot"])))),
                  machine=io.machine_info(), versions=io.package_versions(),
                  date=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    io.atomic_write_json(args.out, report)
    print(f"\n{len(args.points)} points, one vmapped batch, barrier {WARM_RESOLVE.warm_mu:g}")
    print(f"{'any_cond':<12} {'converged':>9} {'solve s':>9} {'compile s':>10} {'max it':>7}")
    for r in results:
        conv = sum(s == "converged" for s in r["statuses"])
        print(f"{r['variant']:<12} {conv:>5}/{len(r['statuses']):<3} {r['solve_seconds']:9.1f} "
              f"{r['compile_seconds']:10.1f} {max(r['iterations']):7d}")
    print(f"same iterations per point: {same}; largest COT difference "
          f"{report['max_cot_difference']:.1e}\nwrote {args.out}")


if __name__ == "__main__":
    main()
