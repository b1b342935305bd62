"""Where the stage solve's compile time goes, beside the IPOPT baseline's build.

Compiles set 5's stage solve (N = 60) as `optimize` does, then the same
program with parts replaced by stand-ins that involve no model, so that the
differences show what each part costs to compile:

- ``full``: the stage solve as it is;
- ``no_hessian``: the Hessian is a constant (no second derivatives);
- ``no_jacobian``: the Jacobian is a constant (the constraint values are
  still computed at the same call site);
- ``no_derivatives``: both;
- ``no_model``: both, and the constraints are a cheap elementwise function
  of the same sizes (the objective, which is cheap, stays);
- ``solver_logic``: as ``no_model``, with a diagonal stand-in for the
  structured KKT factorisation and solve: what is left is the
  interior-point loop itself (filter line search, barrier update,
  inertia-correction loop, restoration).

The stand-in programs are only compiled, never run: they cannot solve
anything. Beside them, ``ipopt_build`` times the strong IPOPT baseline's
build from scratch (CasADi's C code generation and gcc -O1, into an empty
cache): the counterpart of our compile.

Each variant runs in a fresh process (no compilation cache), the variants
in turn, `--repeat` times, so that the VM's drift hits all of them alike.
XLA compiles the kernels of one program on several threads: `--cores 1 2`
runs every variant pinned to the first 1 and then 2 CPU cores (Linux
`sched_setaffinity`, before JAX starts), to show how the compile time
scales with the cores a machine has.
Reported per run: tracing, lowering and XLA compilation (s) and the number
of instructions of the optimised HLO. Writes
`benchmarks/results/compile_breakdown.json`.

    python benchmarks/compile_breakdown.py [--repeat 2] [--variants full no_model ...]
        [--cores 1 2]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VARIANTS = ["full", "no_hessian", "no_jacobian", "no_derivatives", "no_model", "solver_logic",
            "ipopt_build"]


def _stand_in_options(variant, opts):
    """`opts` with the parts `variant` removes replaced by stand-ins."""
    import jax.numpy as jnp

    from jaxbiped.nlp import structured as st

    no_hess = variant in ("no_hessian", "no_derivatives", "no_model", "solver_logic")
    no_jac = variant in ("no_jacobian", "no_derivatives", "no_model", "solver_logic")

    @dataclasses.dataclass(frozen=True)
    class StandInDerivatives(st.StructuredDerivatives):
        def hessian(self, lag, z):
            if not no_hess:
                return super().hessian(lag, z)
            S = self.structure
            K, b, nB = S.nblocks, S.bsize, S.nborder
            tie = 0.0 * jnp.sum(z)  # depends on z, so XLA cannot fold it away
            return st.StructuredHessian(jnp.zeros((K, b, b)) + tie, jnp.zeros((K, b, b)),
                                        jnp.zeros((K, b, nB)), jnp.zeros((nB, nB)), S)

        def value_and_jacobian(self, c, z):
            if not no_jac:
                return super().value_and_jacobian(c, z)
            S = self.structure
            K, R, b, nB = S.nblocks, S.row_idx.shape[1], S.bsize, S.nborder
            v = c(z)
            tie = 0.0 * jnp.sum(v)
            d = jnp.where(jnp.arange(S.m) >= S.m_eq, -1.0, 0.0)
            return v, st.StructuredJacobian(jnp.ones((K, R, b)) + tie, jnp.zeros((K, R, b)),
                                            jnp.zeros((K, R, nB)), d, S)

    D = opts.derivatives
    opts = dataclasses.replace(opts, derivatives=StandInDerivatives(
        D.structure, jvp_batch=D.jvp_batch, hvp_batch=D.hvp_batch))
    if variant == "solver_logic":
        @dataclasses.dataclass(frozen=True)
        class DiagonalKKT(type(opts.kkt_solver)):
            def factor(self, H, J, sigma, delta_w, delta_c):
                d = sigma + delta_w + 1.0 + 0.0 * jnp.sum(J.Ja) + 0.0 * jnp.sum(H.Hd)
                return dict(d=d, dc=jnp.asarray(delta_c) + 1.0), jnp.all(d > 0)

            def solve(self, fac, r_x, r_c):
                return r_x / fac["d"], -r_c / fac["dc"]

        opts = dataclasses.replace(opts, kkt_solver=DiagonalKKT())
    return opts


def _ipopt_build() -> dict:
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from casadi_biped import gait as cg

    with tempfile.TemporaryDirectory() as tmp:
        cg.CACHE_DIR = Path(tmp)
        t0 = time.perf_counter()
        _, seconds = cg.compiled_library()
        wall = time.perf_counter() - t0
    return dict(build_seconds=round(wall, 2), codegen_and_gcc_seconds=round(seconds, 2))


def child(variant: str, cores: int | None = None) -> dict:
    """Run in the subprocess: trace, lower and compile one variant (on the
    first `cores` CPU cores, if given)."""
    if cores is not None:
        os.sched_setaffinity(0, set(sorted(os.sched_getaffinity(0))[:cores]))
    if variant == "ipopt_build":
        return _ipopt_build()
    import jax.numpy as jnp

    import jaxbiped as jb
    from jaxbiped.gait import transcription as tr

    om = sys.modules["jaxbiped.gait.optimize"]
    p, spec = jb.paper_params(5), jb.GaitSpec()
    opts = om.solver_options(spec)
    if variant != "full":
        opts = _stand_in_options(variant, opts)
    mult = om.neutral_multipliers(p, spec)
    if variant in ("no_model", "solver_logic"):
        m_eq, m_in = mult.eq.shape[0], mult.ineq.shape[0]

        def cheap(z, data, w):
            return jnp.sin(z[:m_eq]) * data.params.g, jnp.cos(z[:m_in])

        om._constraints = lambda key: cheap
    z = tr.flatten(jb.default_guess(p, spec))
    args = (p, spec, z, jnp.array([0.0, 1.0, 0.01]), opts, mult, jnp.asarray(0.1),
            jnp.asarray(0.01))
    t0 = time.perf_counter()
    traced = om._solve_stage_jit.trace(*args)
    t1 = time.perf_counter()
    lowered = traced.lower()
    t2 = time.perf_counter()
    compiled = lowered.compile()
    t3 = time.perf_counter()
    instructions = sum(1 for line in compiled.as_text().splitlines() if " = " in line)
    return dict(trace_seconds=round(t1 - t0, 2), lower_seconds=round(t2 - t1, 2),
                compile_seconds=round(t3 - t2, 2), total_seconds=round(t3 - t0, 2),
                hlo_instructions=instructions)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--variants", nargs="+", default=VARIANTS, choices=VARIANTS)
    ap.add_argument("--cores", type=int, nargs="+", default=None,
                    help="pin each run to this many CPU cores (several: one round each)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--child-cores", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--out", type=Path,
                    default=ROOT / "benchmarks" / "results" / "compile_breakdown.json")
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(args.child, args.child_cores)))
        return
    available = len(os.sched_getaffinity(0))
    for c in args.cores or []:
        if not 1 <= c <= available:
            raise SystemExit(f"--cores: {c} is not between 1 and the {available} cores available")
    from jaxbiped import io

    # (label, variant, cores): the label is the variant's name, with the
    # cores it was pinned to when --cores is given
    jobs = [(name if c is None else f"{name}@{c}cores", name, c)
            for c in (args.cores or [None]) for name in args.variants]
    runs = {label: [] for label, _, _ in jobs}
    for r in range(args.repeat):
        for label, name, c in jobs:
            cmd = [sys.executable, __file__, "--child", name]
            if c is not None:
                cmd += ["--child-cores", str(c)]
            proc = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
            if proc.returncode:
                raise SystemExit(f"{label} failed:\n{proc.stderr[-3000:]}")
            res = json.loads(proc.stdout.strip().splitlines()[-1])
            runs[label].append(res)
            print(f"run {r + 1} {label:15s} " + ", ".join(f"{k} {v}" for k, v in res.items()),
                  flush=True)
    key = {label: ("build_seconds" if name == "ipopt_build" else "total_seconds")
           for label, name, _ in jobs}
    median = {name: statistics.median(x[key[name]] for x in rs) for name, rs in runs.items()}
    report = dict(benchmark="compile_breakdown", problem="paper set 5 stage solve, N = 60",
                  variants=args.variants, cores=args.cores, cores_available=available,
                  runs=runs, median_seconds=median,
                  machine=io.machine_info(), versions=io.package_versions(),
                  date=time.strftime("%Y-%m-%d"))
    io.atomic_write_json(args.out, report)
    print("\n| variant | tracing + lowering + compile (s), median |")
    print("|---|---|")
    for name, v in median.items():
        print(f"| {name} | {v:.1f} |")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
