"""What XLA spends the stage solve's compilation on, from XLA's own timers.

Compiles set 5's stage solve (N = 60) once, as `compile_breakdown.py`'s
``full`` variant does, in a child process with no
compilation cache, with XLA's CPU compiler timers logged
(``TF_CPP_VMODULE=cpu_compiler=1,hlo_pass_pipeline=1``) and the optimised
LLVM IR of every kernel dumped to a temporary folder. Reports:

- tracing, lowering and XLA's compile, as measured around the calls;
- XLA's HLO pass pipeline (one thread) and the rest of the compile, which is
  code generation, kernel by kernel, on one thread per core;
- the HLO passes that took longest (nested pipelines count in their parent
  too);
- the number of kernels and the bytes of optimised LLVM IR, the largest
  kernels, and kernels and IR grouped two ways: by the solver part that
  emitted them (the names of `jaxbiped.nlp._scope.part`, such as
  ``iterate/hessian`` or ``line_search/kkt_solve/gmres``), and by the full
  JAX scope (`jvp(transpose(...))` is a Hessian-vector product, `jvp(...)`
  a Jacobian push, and so on).

Writing the IR adds a little to the compile; the timings are for reading
proportions, not for comparison with `compile_breakdown.py`. Writes
`benchmarks/results/compile_anatomy.json`.

    python benchmarks/compile_anatomy.py [--out FILE]
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODULE = "jit_solve_stage"


def child():
    """In the subprocess: trace, lower and compile the stage solve as
    `compile_breakdown.py`'s ``full`` variant does, and print its times."""
    from compile_breakdown import child as breakdown_child

    print("RESULT " + json.dumps(breakdown_child("full")))


_UNITS = {"us": 1e-6, "ms": 1e-3, "s": 1.0}


def _seconds(value, unit):
    return float(value) * _UNITS[unit]


def parse_log(log: str):
    """(HLO pass seconds by pass, pipeline seconds, whole-compile seconds) of MODULE."""
    lines = log.splitlines()
    end = next(i for i, l in enumerate(lines) if f"Running HLO passes on [{MODULE}]" in l)
    start = max((i for i, l in enumerate(lines[:end]) if "Running HLO passes on [" in l), default=-1)
    passes = collections.Counter()
    for line in lines[start + 1:end]:
        m = re.search(r"HLO pass: (\S+) time: ([0-9.]+) (us|ms|s) ", line)
        if m:
            passes[m.group(1)] += _seconds(m.group(2), m.group(3))
    m = re.search(r"time: ([0-9.]+) (us|ms|s) ", lines[end])
    pipeline = _seconds(m.group(1), m.group(2))
    whole = None
    for line in lines[end:]:
        m = re.search(rf"Compiling \[{MODULE}\] for CPU using JIT time: ([0-9.]+) (us|ms|s) ", line)
        if m:
            whole = _seconds(m.group(1), m.group(2))
            break
    return passes, pipeline, whole


def _scope(op_name: str) -> str:
    parts = op_name.split("/")[1:-1]  # drop the jit(...) root and the op itself
    return "/".join(p for p in parts if p not in ("while", "body", "closed_call")) or "(top level)"


def _part(op_name: str, parts) -> str:
    """The solver parts (names in `parts`) in op_name, outermost first."""
    names = [t for t in re.findall(r"[A-Za-z_]\w*", op_name) if t in parts]
    return "/".join(names) or "(outside the named parts)"


def kernels(dump: Path):
    """[(kernel name, IR bytes, JAX scope, solver part)] of MODULE's optimised
    kernels. A kernel that XLA made without metadata (a copy, a dot split off
    by a pass) has no scope; its part is the one most of the operations of
    its computation (a loop body, say) belong to."""
    from jaxbiped.nlp._scope import PARTS

    hlo = next(dump.glob(f"*{MODULE}.cpu_after_optimizations.txt")).read_text()
    op_name, computation = {}, {}
    parts_in = collections.defaultdict(collections.Counter)
    comp = None
    for line in hlo.splitlines():
        m = re.match(r"(?:ENTRY )?%([\w.\-]+) ", line)
        if m:
            comp = m.group(1)
            continue
        m = re.match(r"\s*(?:ROOT )?%([\w.\-]+) = ", line)
        if m and comp is not None:
            computation[m.group(1)] = comp
            o = re.search(r'op_name="([^"]*)"', line)
            if o:
                op_name.setdefault(m.group(1), o.group(1))
                parts_in[comp][_part(o.group(1), PARTS)] += 1
    out = []
    for f in dump.glob(f"*{MODULE}.*.ir-with-opt.ll"):
        name = f.name.split(f"{MODULE}.", 1)[1].removesuffix(".ir-with-opt.ll")
        name = name.removeprefix("__compute_module_").removesuffix("_kernel_module")
        name = name.removesuffix("_elemental")
        if name in op_name:
            scope, part = _scope(op_name[name]), _part(op_name[name], PARTS)
        else:
            near = parts_in.get(computation.get(name))
            scope = "(no scope recorded)"
            part = near.most_common(1)[0][0] if near else "(outside the named parts)"
        out.append((name, f.stat().st_size, scope, part))
    return sorted(out, key=lambda k: -k[1])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "compile_anatomy.json")
    args = ap.parse_args(argv)
    if args.child:
        child()
        return
    sys.path.insert(0, str(ROOT))
    from jaxbiped import io

    with tempfile.TemporaryDirectory() as tmp:
        dump = Path(tmp)
        env = dict(os.environ, TF_CPP_MIN_LOG_LEVEL="0",
                   TF_CPP_VMODULE="cpu_compiler=1,hlo_pass_pipeline=1",
                   XLA_FLAGS=(os.environ.get("XLA_FLAGS", "") + f" --xla_dump_to={dump}"
                              " --xla_dump_hlo_as_text"
                              f" --xla_dump_hlo_module_re={MODULE}").strip(),
                   JAXBIPED_CACHE_DIR=str(dump / "no-cache"))
        env.pop("JAX_COMPILATION_CACHE_DIR", None)
        proc = subprocess.run([sys.executable, __file__, "--child"], env=env, capture_output=True,
                              text=True)
        if proc.returncode != 0:
            sys.stderr.write(proc.stderr[-4000:])
            raise SystemExit(f"child process failed ({proc.returncode})")
        times = json.loads(next(l for l in proc.stdout.splitlines()
                                if l.startswith("RESULT "))[len("RESULT "):])
        passes, pipeline, whole = parse_log(proc.stderr)
        ks = kernels(dump)
    groups = collections.defaultdict(lambda: [0, 0])
    by_part = collections.defaultdict(lambda: [0, 0])
    for _, size, sc, pt in ks:
        groups[sc][0] += 1
        groups[sc][1] += size
        by_part[pt][0] += 1
        by_part[pt][1] += size
    total_ir = sum(k[1] for k in ks)
    report = dict(
        benchmark="compile_anatomy", problem="paper set 5 stage solve, N = 60",
        **times, hlo_passes_seconds=pipeline, xla_compile_logged_seconds=whole,
        codegen_and_rest_seconds=None if whole is None else whole - pipeline,
        slowest_hlo_passes={k: round(v, 3) for k, v in passes.most_common(12)},
        kernels=len(ks), ir_bytes=total_ir,
        largest_kernels=[dict(name=n, ir_bytes=s, scope=sc, part=pt) for n, s, sc, pt in ks[:12]],
        by_part=[dict(part=pt, kernels=n, ir_bytes=b)
                 for pt, (n, b) in sorted(by_part.items(), key=lambda t: -t[1][1])],
        by_scope=[dict(scope=sc, kernels=n, ir_bytes=b)
                  for sc, (n, b) in sorted(groups.items(), key=lambda t: -t[1][1])],
        machine=io.machine_info(), versions=io.package_versions(),
        date=time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    io.atomic_write_json(args.out, report)
    print(f"trace + lower {times['trace_seconds'] + times['lower_seconds']:.1f} s, XLA compile "
          f"{times['compile_seconds']:.1f} s: HLO passes {pipeline:.1f} s, the rest "
          f"(code generation) {report['codegen_and_rest_seconds']:.1f} s")
    print("slowest HLO passes (s): " + ", ".join(f"{k} {v:.2f}" for k, v in passes.most_common(5)))
    print(f"{len(ks)} kernels, {total_ir / 1e6:.1f} MB of optimised LLVM IR; largest "
          f"{ks[0][1] / 1e3:.0f} kB ({ks[0][0]}, {ks[0][2]})")
    print("kernels | IR (MB) | share | solver part")
    for row in report["by_part"]:
        print(f"{row['kernels']:7d} | {row['ir_bytes'] / 1e6:7.2f} | "
              f"{row['ir_bytes'] / total_ir:5.1%} | {row['part']}")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
