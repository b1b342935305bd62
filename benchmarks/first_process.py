"""The first gait solve of a new process, jaxbiped beside IPOPT.

What a user waits for when a script or notebook starts: each run is a fresh
Python process that solves paper set 5 (N = 60, default guess and
continuation) once and exits. Timed inside the process from its first line:
the imports, the setup, the solve call, and the whole.

- jaxbiped: `jaxbiped.enable_compilation_cache` on a new, empty folder, then
  `jaxbiped.optimize` (which finds the sparsity pattern and compiles the
  stage solve, or reads both from the folder); run twice on that folder:
  **empty cache**, then **warm cache** (the folder as the first run left it).
- IPOPT strong: `support.casadi_biped.gait.GaitSolver("strong")` with its
  library folder pointed at a new, empty one (CasADi generates the C code and
  gcc compiles it), then `solve`; run twice on that folder likewise.

    python -m benchmarks first_process
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

from .tables import fmt, md_table

NAME = "first_process"
COMPARES = (
    "The first gait solve of a fresh process (paper set 5, N = 60): imports, setup, solve and "
    "the whole wall time, with an empty cache and with the cache the previous run left, "
    "jaxbiped (persistent XLA cache and sparsity pattern) beside IPOPT strong (the "
    "generated-C library's folder)."
)
FULL = {"repeat": 2, "knots": 60}
QUICK = {"repeat": 1, "knots": 20}

ROOT = Path(__file__).resolve().parents[1]

_JAXBIPED = """
import json, sys, time
t0 = time.perf_counter()
import jaxbiped as jb
from benchmarks.specs import baseline_spec
t_import = time.perf_counter()
jb.enable_compilation_cache(sys.argv[1])
spec = baseline_spec(int(sys.argv[2]))
sol = jb.optimize(jb.paper_params(5), spec)
t_end = time.perf_counter()
print(json.dumps(dict(
    status=sol.status, iterations=sol.iterations, cot=sol.cot,
    import_seconds=t_import - t0, call_seconds=t_end - t_import,
    compile_seconds=sol.compile_seconds, solve_seconds=sol.solve_seconds,
    total_seconds=t_end - t0,
)))
"""

_IPOPT = """
import json, sys, time
t0 = time.perf_counter()
import numpy as np
from support.casadi_biped import gait as cg
t_import = time.perf_counter()
cg.CACHE_DIR = sys.argv[1]
solver = cg.GaitSolver("strong", N=int(sys.argv[2]))
t_setup = time.perf_counter()
sol = solver.solve(np.asarray(json.loads(sys.argv[3])))
t_end = time.perf_counter()
print(json.dumps(dict(
    status="converged" if sol.stages[-1].success else "failed",
    iterations=int(sol.iters), cot=float(sol.cot_reg),
    import_seconds=t_import - t0, setup_seconds=t_setup - t_import,
    compile_seconds=float(solver.compile_s), solve_seconds=float(sol.solve_time),
    call_seconds=t_end - t_import, total_seconds=t_end - t0,
)))
"""


def _run(script, folder, knots):
    from jaxbiped import model

    masses = json.dumps(list(map(float, model.paper_params(5).masses)))
    out = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(script), str(folder), str(knots), masses],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=False,
    )
    if out.returncode != 0:
        raise RuntimeError(f"the timed process failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def run(repeat, knots):
    runs = {"jaxbiped": {"empty": [], "warm": []}, "ipopt": {"empty": [], "warm": []}}
    for r in range(repeat):
        for solver, script in (("jaxbiped", _JAXBIPED), ("ipopt", _IPOPT)):
            with tempfile.TemporaryDirectory(prefix=f"first_process_{solver}_") as folder:
                for state in ("empty", "warm"):
                    res = _run(script, folder, knots)
                    runs[solver][state].append(res)
                    print(
                        f"run {r + 1}, {solver}, {state} cache: {res['status']} "
                        f"{res['iterations']} it, total {res['total_seconds']:.1f} s "
                        f"(imports {res['import_seconds']:.1f} s, compile "
                        f"{res['compile_seconds']:.1f} s, solve {res['solve_seconds']:.2f} s)",
                        flush=True,
                    )
    medians = {
        solver: {
            state: {
                k: statistics.median(x[k] for x in rr) for k in rr[0] if isinstance(rr[0][k], float)
            }
            for state, rr in by_state.items()
        }
        for solver, by_state in runs.items()
    }
    return {
        "problem": f"paper set 5, N = {knots}",
        "repeat": repeat,
        "runs": runs,
        "median": medians,
    }


def table(res):
    med = res["median"]
    rows = []
    for solver, label in (("jaxbiped", "jaxbiped"), ("ipopt", "IPOPT strong")):
        for state in ("empty", "warm"):
            m = med[solver][state]
            setup = m.get("setup_seconds", m["call_seconds"] - m["solve_seconds"])
            rows.append(
                (
                    label,
                    f"{state} cache",
                    fmt(m["total_seconds"]),
                    fmt(m["import_seconds"]),
                    fmt(setup),
                    fmt(m["compile_seconds"]),
                    fmt(m["solve_seconds"]),
                )
            )
    return (
        f"{res['problem']}; medians of {res['repeat']} runs, each a new process. Setup: "
        "jaxbiped's sparsity pattern, tracing and compilation (or loading), i.e. the solve "
        "call minus the solve; IPOPT's CasADi build, code generation and gcc (or loading the "
        "library). Compile: jaxbiped's stage-solve compilation or load; IPOPT's code "
        "generation and gcc (0 when the library was found).\n\n"
        + md_table(
            [
                "solver",
                "start",
                "total (s)",
                "imports (s)",
                "setup (s)",
                "compile (s)",
                "solve (s)",
            ],
            rows,
        )
    )


def headline(res):
    med = res["median"]
    return (
        "first process, total: jaxbiped "
        f"{fmt(med['jaxbiped']['empty']['total_seconds'])} s empty cache, "
        f"{fmt(med['jaxbiped']['warm']['total_seconds'])} s warm; IPOPT "
        f"{fmt(med['ipopt']['empty']['total_seconds'])} s, "
        f"{fmt(med['ipopt']['warm']['total_seconds'])} s"
    )
