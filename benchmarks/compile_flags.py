"""XLA compiler options against the stage solve's compile time and run time.

Each configuration runs in a fresh process (no compilation cache), in turn,
`--repeat` times, so that the VM's drift hits all of them alike. A process
compiles set 5's stage solve (N = 60) with `jax.jit(...,
compiler_options=...)`, then runs the cold solve twice and the warm re-solve
(torso +0.5 kg) five times, and reports compile time (tracing, lowering and
XLA compilation, as `optimize` reports it), both cold solve times,
iterations, COT and the median warm time. Writes
`benchmarks/results/compile_flags.json`.

    python benchmarks/compile_flags.py [--repeat 2] [--configs default fast_compile llvm_O0]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CONFIGS = {
    "default": {},
    "fast_compile": {"xla_cpu_opt_preset": "CPU_OPT_PRESET_FAST_COMPILE"},
    "llvm_O0": {"xla_backend_optimization_level": 0},
    "llvm_O1": {"xla_backend_optimization_level": 1},
    "no_fusion_emitters": {"xla_cpu_use_fusion_emitters": False},
    "no_fusion_emitters_O1": {"xla_cpu_use_fusion_emitters": False,
                              "xla_backend_optimization_level": 1},
    # an empty list of fusion types: no dot goes to YNNPACK (XLA's CPU
    # library kernels, 73 "ynn_fusion" kernels in the stage solve); XLA
    # emits the dots itself
    "no_ynn": {"xla_cpu_experimental_ynn_fusion_type": ""},
    "no_fusion_emitters_no_ynn": {"xla_cpu_use_fusion_emitters": False,
                                  "xla_cpu_experimental_ynn_fusion_type": ""},
    # LLVM vectorises for 128-bit registers instead of XLA's default 256
    "vector_width_128": {"xla_cpu_prefer_vector_width": 128},
    # XLA's default instruction scheduler instead of the one that favours
    # running independent operations concurrently
    "no_concurrency_scheduler": {"xla_cpu_enable_concurrency_optimized_scheduler": False},
    # without the two slowest HLO passes (compile_anatomy.py), which hoist
    # loop-invariant code and drop unused loop state: no operation changes,
    # but the fusions formed after them do, and with them the round-off
    "no_licm": {"xla_disable_hlo_passes": "while-loop-invariant-code-motion"},
    "no_while_simplifier": {"xla_disable_hlo_passes": "simplify-while-loops"},
    "no_licm_no_while_simplifier": {
        "xla_disable_hlo_passes": "while-loop-invariant-code-motion,simplify-while-loops"},
    "llvm_no_expensive_passes": {"xla_llvm_disable_expensive_passes": True},
}


def child(opts: dict) -> dict:
    """Run in the subprocess: compile with `opts`, solve, report."""
    import jax
    import numpy as np

    import jaxbiped as jb
    optimize_module = sys.modules["jaxbiped.gait.optimize"]
    optimize_module._solve_stage_jit = jax.jit(optimize_module.solve_stage, static_argnames=("options",),
                                               compiler_options=opts or None)
    p = jb.paper_params(5)
    spec = jb.GaitSpec()
    sol = jb.optimize(p, spec)
    again = jb.optimize(p, spec)
    heavier = jb.from_masses(np.asarray(p.masses) + np.array([0, 0, 0, 0, 0.5]))
    warm = [jb.optimize(heavier, spec, init=sol) for _ in range(5)]
    return dict(compile_seconds=sol.compile_seconds, cold_seconds=[sol.solve_seconds, again.solve_seconds],
                iterations=sol.iterations, cot=sol.cot, warm_iterations=warm[0].iterations,
                warm_seconds_median=statistics.median(w.solve_seconds for w in warm))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--configs", nargs="+", default=["default", "fast_compile", "llvm_O0"],
                    choices=sorted(CONFIGS))
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "compile_flags.json")
    args = ap.parse_args(argv)
    if args.child is not None:
        print("RESULT " + json.dumps(child(json.loads(args.child))))
        return
    if args.repeat < 1:
        raise SystemExit("--repeat must be >= 1")
    sys.path.insert(0, str(ROOT))
    from jaxbiped import io

    runs = {name: [] for name in args.configs}
    for r in range(args.repeat):
        for name in args.configs:
            proc = subprocess.run([sys.executable, __file__, "--child", json.dumps(CONFIGS[name])],
                                  capture_output=True, text=True, cwd=ROOT)
            line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")), None)
            if line is None:
                raise SystemExit(f"{name}: the child process failed:\n{proc.stderr[-2000:]}")
            runs[name].append(json.loads(line[len("RESULT "):]))
            x = runs[name][-1]
            print(f"run {r + 1} {name:<18} compile {x['compile_seconds']:5.1f} s, cold "
                  f"{x['cold_seconds'][0]:5.2f} / {x['cold_seconds'][1]:5.2f} s ({x['iterations']} it, "
                  f"COT {x['cot']:.5f}), warm {x['warm_iterations']} it {x['warm_seconds_median']:.3f} s",
                  flush=True)
    report = dict(options={n: CONFIGS[n] for n in args.configs}, runs=runs, machine=io.machine_info(),
                  versions=io.package_versions(), date=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    io.atomic_write_json(args.out, report)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
