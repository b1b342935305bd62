"""Reproducible mode (`jaxbiped.reproducible`) against the default numerics.

One machine stands in for several x86 CPUs: each emulated machine is the
environment another CPU would give the default mode, an XLA:CPU instruction
set cap (``--xla_cpu_max_isa``: vector width, FMA, CPU tuning) with the
OpenBLAS kernels such a CPU gets (``OPENBLAS_CORETYPE``), or the host with
one core (the thread pools' size). Only the caps this CPU supports are used.
Every configuration runs in its own process, since XLA and OpenBLAS read
their settings once, at start; no persistent compilation cache is used.

For each machine, in the default mode and in the reproducible mode (the
mode's settings on top of the machine's):

- the set-5 gait solve (`jaxbiped.gait.optimize`, default guess): sha256 of
  the bytes of q, dq and u, iterations, status, COT; `repeat` solves, to
  check that a process repeats itself and to time it (solve time after
  compilation, median; the compile time of the first call);
- a best-of-K search: the solve from K starts (`default_guess` with swing
  knee lifts and torso leans of `STARTS`), and the start whose converged
  optimum has the lowest COT.

Then, per mode: how many different results the machines gave, and for how
many pairs of machines the best-of-K chose the same start and the same
optimum (COT equal to 1e-6 relative). The reproducible mode needs AVX: the
SSE4.2 machine runs in the default mode only (a real SSE4.2 CPU could not
run the mode's AVX code).

    python -m benchmarks reproducible
"""

from __future__ import annotations

import hashlib
import itertools
import json
import os
import statistics
import subprocess
import sys
import time

from .tables import fmt, md_table

NAME = "reproducible"
COMPARES = (
    "The set-5 gait solve and a best-of-K search in the default numerics and in "
    "`jaxbiped.reproducible`'s mode, on emulated x86 machines (XLA:CPU ISA caps with the "
    "matching OpenBLAS kernels, one core): bitwise equality of the optima across machines, "
    "agreement of the best-of-K choice, and the mode's cost (solve time after compilation, "
    "compile time), each configuration in a fresh process."
)
# N = 20 only: each of the 11 configurations is a fresh process that compiles
# its solve, so N = 60 (its compile and its longer solves) makes this an hour
FULL = {"knots": [20], "repeat": 3, "starts": 4, "timeout": 3000}
QUICK = {"knots": [10], "repeat": 1, "starts": 2, "timeout": 900, "machines": ["host", "avx2"]}

#: emulated machine -> (the /proc/cpuinfo flag it needs, its environment, cores)
MACHINES = {
    "host": (None, {}, None),
    "host_1_core": (None, {}, 1),
    "avx512": (
        "avx512f",
        {"XLA_FLAGS": "--xla_cpu_max_isa=AVX512", "OPENBLAS_CORETYPE": "SkylakeX"},
        None,
    ),
    "avx2": ("avx2", {"XLA_FLAGS": "--xla_cpu_max_isa=AVX2", "OPENBLAS_CORETYPE": "Haswell"}, None),
    # a CPU without FMA: glibc's math functions without their FMA builds too
    "avx": (
        "avx",
        {
            "XLA_FLAGS": "--xla_cpu_max_isa=AVX",
            "OPENBLAS_CORETYPE": "Sandybridge",
            "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA",
        },
        None,
    ),
    "sse4_2": (
        "sse4_2",
        {
            "XLA_FLAGS": "--xla_cpu_max_isa=SSE4_2",
            "OPENBLAS_CORETYPE": "Nehalem",
            "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX,-AVX2,-FMA",
        },
        None,
    ),
}
#: machines below the mode's instruction set
DEFAULT_ONLY = ("sse4_2",)
#: (swing knee lift in rad, torso lean in rad) of the best-of-K starts, in order
STARTS = ((1.0, 0.0), (0.6, 0.0), (1.4, 0.0), (1.0, -0.1), (0.6, -0.1), (1.4, -0.1), (1.0, 0.1))
#: the variables a machine or the mode sets
_VARIABLES = ("XLA_FLAGS", "GLIBC_TUNABLES", "OPENBLAS_CORETYPE", "OPENBLAS_NUM_THREADS")
#: relative COT difference below which two optima count as the same
SAME_COT = 1e-6


def _cpu_flags() -> set[str]:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def _digest(sol) -> str:
    import numpy as np

    h = hashlib.sha256()
    for a in (sol.q, sol.dq, sol.u):
        h.update(np.ascontiguousarray(np.asarray(a, dtype=np.float64)).tobytes())
    return h.hexdigest()


def worker(knots: int, repeat: int, starts: int) -> dict:
    """The measurements of one configuration (run in the child process)."""
    from jaxbiped import model, reproducible
    from jaxbiped.gait import GaitSpec, default_guess, optimize

    p = model.paper_params(5)
    spec = GaitSpec() if knots == 60 else GaitSpec(knots=knots, exempt=min(5, (knots - 1) // 2))
    sols = [optimize(p, spec) for _ in range(repeat)]
    first = sols[0]
    found = []
    for lift, lean in STARTS[:starts]:
        s = optimize(p, spec, default_guess(p, spec, lift=lift, lean=lean))
        found.append(
            {
                "converged": s.converged,
                "cot": s.cot,
                "iterations": s.iterations,
                "sha256": _digest(s),
            }
        )
    ok = [i for i, f in enumerate(found) if f["converged"]]
    best = min(ok, key=lambda i: found[i]["cot"]) if ok else None
    return {
        "numerics": reproducible.mode(),
        "sha256": _digest(first),
        "repeats_equal": len({_digest(s) for s in sols}) == 1,
        "status": first.status,
        "converged": first.converged,
        "iterations": first.iterations,
        "cot": first.cot,
        "compile_seconds_first_call": first.compile_seconds,
        "solve_seconds": [s.solve_seconds for s in sols],
        "solve_seconds_median": statistics.median(s.solve_seconds for s in sols),
        "starts": found,
        "best_start": best,
        "best_cot": None if best is None else found[best]["cot"],
    }


def _child_env(machine_env: dict, reproducible_mode: bool) -> dict:
    from jaxbiped import reproducible

    env = {k: v for k, v in os.environ.items() if k not in _VARIABLES}
    # compile times are measured: no persistent cache in the child
    env.pop("JAX_COMPILATION_CACHE_DIR", None)
    env.update(machine_env)
    if reproducible_mode:
        env.update(reproducible.environment(env))
    return env


def _run_child(
    machine: str, reproducible_mode: bool, knots: int, repeat: int, starts: int, timeout: float
):
    _, machine_env, cores = MACHINES[machine]
    env = _child_env(machine_env, reproducible_mode)
    code = (
        "import json, sys; from benchmarks.reproducible import worker; "
        f"print('RESULT ' + json.dumps(worker({knots}, {repeat}, {starts})))"
    )
    if cores is not None:
        # the child pins itself first thing: a preexec_fn would run Python in a
        # fork of this (JAX-threaded) process
        cpus = sorted(os.sched_getaffinity(0))[:cores]
        code = f"import os; os.sched_setaffinity(0, {cpus!r})\n" + code

    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-c", code],
        env=env,
        cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode != 0 or not lines:
        raise RuntimeError(
            f"{machine} ({'reproducible' if reproducible_mode else 'default'}) failed:\n{proc.stderr[-3000:]}"
        )
    out = json.loads(lines[-1][len("RESULT ") :])
    out["process_seconds"] = time.perf_counter() - t0
    out["environment"] = {k: env[k] for k in _VARIABLES if k in env}
    out["cores"] = cores
    return out


def _agreement(rows: dict) -> dict:
    """Pairs of machines whose best-of-K chose the same start / the same optimum."""
    pairs = list(itertools.combinations(sorted(rows), 2))
    same_start = same_optimum = 0
    for a, b in pairs:
        ra, rb = rows[a], rows[b]
        if ra["best_start"] is not None and ra["best_start"] == rb["best_start"]:
            same_start += 1
        if ra["best_cot"] is not None and rb["best_cot"] is not None:
            if abs(ra["best_cot"] - rb["best_cot"]) <= SAME_COT * abs(rb["best_cot"]):
                same_optimum += 1
    return {"pairs": len(pairs), "same_start": same_start, "same_optimum": same_optimum}


def _summary(rows: dict) -> dict:
    return {
        "machines": len(rows),
        "distinct_results": len({r["sha256"] for r in rows.values()}),
        "distinct_iterations": sorted({r["iterations"] for r in rows.values()}),
        "cot_range": [min(r["cot"] for r in rows.values()), max(r["cot"] for r in rows.values())],
        "repeats_equal": all(r["repeats_equal"] for r in rows.values()),
        "distinct_start_results": [
            len({r["starts"][i]["sha256"] for r in rows.values()})
            for i in range(len(next(iter(rows.values()))["starts"]))
        ],
        "best_of_k": _agreement(rows),
    }


def run(knots, repeat, starts, timeout, machines=None):
    flags = _cpu_flags()
    names = [m for m in (machines or MACHINES) if MACHINES[m][0] is None or MACHINES[m][0] in flags]
    if len(os.sched_getaffinity(0)) < 2:
        names = [m for m in names if m != "host_1_core"]
    out = {"machines": {m: {"environment": MACHINES[m][1], "cores": MACHINES[m][2]} for m in names}}
    out["starts"] = [{"lift": a, "lean": b} for a, b in STARTS[:starts]]
    out["knots"] = {}
    for n in knots:
        by_mode = {}
        for mode in ("default", "reproducible"):
            rows = {}
            for m in names:
                if mode == "reproducible" and m in DEFAULT_ONLY:
                    continue
                rows[m] = r = _run_child(m, mode == "reproducible", n, repeat, starts, timeout)
                print(
                    f"N={n} {mode:<12} {m:<11} {r['sha256'][:12]} {r['status']} "
                    f"{r['iterations']} it COT {r['cot']:.6f} solve {r['solve_seconds_median']:.2f} s "
                    f"compile {r['compile_seconds_first_call']:.1f} s best start {r['best_start']}",
                    flush=True,
                )
            by_mode[mode] = {"runs": rows, "summary": _summary(rows)}
        d, r = by_mode["default"]["runs"]["host"], by_mode["reproducible"]["runs"]["host"]
        by_mode["cost_on_host"] = {
            "solve_seconds_median_default": d["solve_seconds_median"],
            "solve_seconds_median_reproducible": r["solve_seconds_median"],
            "solve_ratio_reproducible_over_default": r["solve_seconds_median"]
            / d["solve_seconds_median"],
            "compile_seconds_default": d["compile_seconds_first_call"],
            "compile_seconds_reproducible": r["compile_seconds_first_call"],
            "note": "solve time per iteration differs from the total when the two modes "
            "take different paths; see the iterations",
            "solve_seconds_per_iteration_default": d["solve_seconds_median"] / d["iterations"],
            "solve_seconds_per_iteration_reproducible": r["solve_seconds_median"] / r["iterations"],
        }
        out["knots"][str(n)] = by_mode
    return out


def table(res):
    rows = []
    for n, by_mode in res["knots"].items():
        c = by_mode["cost_on_host"]
        for mode in ("default", "reproducible"):
            s = by_mode[mode]["summary"]
            b = s["best_of_k"]
            rows.append(
                (
                    n,
                    mode,
                    s["machines"],
                    s["distinct_results"],
                    ", ".join(str(i) for i in s["distinct_iterations"]),
                    f"{fmt(s['cot_range'][0], 5)} - {fmt(s['cot_range'][1], 5)}",
                    f"{b['same_start']} / {b['same_optimum']} of {b['pairs']}",
                    fmt(c[f"solve_seconds_median_{mode}"]),
                    fmt(c[f"solve_seconds_per_iteration_{mode}"] * 1e3),
                    fmt(c[f"compile_seconds_{mode}"]),
                )
            )
    return (
        "Set 5 from the default guess on the emulated machines; distinct results: different "
        "sha256 of (q, dq, u); best-of-K: machine pairs choosing the same start / the same "
        "optimum. Times on the host machine.\n\n"
        + md_table(
            [
                "N",
                "numerics",
                "machines",
                "distinct results",
                "iterations",
                "COT range",
                "best-of-K agree",
                "solve (s)",
                "per iteration (ms)",
                "compile (s)",
            ],
            rows,
        )
    )


def headline(res):
    n = max(res["knots"], key=int)
    b = res["knots"][n]
    d, r = b["default"]["summary"], b["reproducible"]["summary"]
    c = b["cost_on_host"]
    return (
        f"N={n}: {d['distinct_results']} different optima on {d['machines']} machines by default, "
        f"{r['distinct_results']} on {r['machines']} in reproducible mode; its time per "
        f"iteration x{fmt(c['solve_seconds_per_iteration_reproducible'] / c['solve_seconds_per_iteration_default'])}"
    )
