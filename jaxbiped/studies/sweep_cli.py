"""``jaxbiped sweep``: a resumable gait sweep over mass distributions, in this
process, on local worker processes (``--workers N``) or on a running Dask
scheduler (``--scheduler ADDRESS``). I/O only."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..distributed import add_executor_options, check_executor_options


def add_parser(sub) -> argparse.ArgumentParser:
    """Register ``jaxbiped sweep`` on an argparse sub-parsers object."""
    p = sub.add_parser(
        "sweep",
        help="optimize the gait for many mass distributions (resumable; local or Dask workers)",
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--masses-file",
        type=Path,
        default=None,
        help="(P, 5) link masses in kg, one point a row: .npy, or text (spaces or commas)",
    )
    g.add_argument(
        "--sets",
        type=int,
        nargs="+",
        default=None,
        metavar="S",
        help="paper mass sets 1..5 (default: all five)",
    )
    p.add_argument("--knots", type=int, default=60, help="intervals N (default 60)")
    p.add_argument(
        "--out",
        type=Path,
        required=True,
        help="directory of the sweep: points/NNNNN.npz, sweep.json, summary.json; "
        "a rerun loads the finished points",
    )
    add_executor_options(p, "the solves")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help="print one JSON object at the end")
    p.set_defaults(func=run)
    return p


def _masses(args):
    import numpy as np

    from ..model import PAPER_MASS_SETS

    if args.masses_file is not None:
        f = args.masses_file
        if not f.is_file():
            raise ValueError(f"--masses-file: no such file {f}")
        if f.suffix == ".npy":
            return np.load(f)
        text = f.read_text().replace(",", " ")
        return np.array([[float(v) for v in line.split()] for line in text.splitlines() if line])
    sets = args.sets if args.sets is not None else [1, 2, 3, 4, 5]
    for s in sets:
        if s not in PAPER_MASS_SETS:
            raise ValueError(f"--sets: paper mass sets are 1..5, got {s}")
    return np.array([PAPER_MASS_SETS[s] for s in sets], float)


def run(args) -> int:
    import numpy as np

    from ..cache import enable_compilation_cache
    from ..distributed import executor as make_executor
    from ..gait import GaitSpec
    from ..io import atomic_write_json
    from .sweep import sweep_gaits

    if args.knots < 2:
        raise ValueError(f"--knots must be >= 2, got {args.knots}")
    check_executor_options(args)
    masses = _masses(args)
    # the exempt knots of `jaxbiped optimize` for the same N
    spec = GaitSpec(
        knots=args.knots, exempt=5 if args.knots >= 60 else max(1, round(args.knots / 12))
    )
    enable_compilation_cache()  # before the pool starts: its workers use the same folder
    with make_executor(args.workers, args.scheduler) as ex:
        # without an executor: in this process, one point at a time (the fast form on a CPU)
        kw = dict(chunk=1) if ex is None else dict(executor=ex)
        res = sweep_gaits(masses, spec, out_dir=args.out, progress=not args.no_progress, **kw)
    rows = res.rows()
    for i, msg in res.errors.items():
        rows[i]["error"] = msg
    summary = dict(
        knots=args.knots,
        points=len(rows),
        converged=int(res.converged.sum()),
        errors=len(res.errors),
        # solved by this run (the others were loaded); known with workers only
        solved=None if res.point_seconds is None else int(np.isfinite(res.point_seconds).sum()),
        wall_seconds=res.wall_seconds,
        rows=rows,
    )
    atomic_write_json(args.out / "summary.json", summary)
    if args.json:
        print(json.dumps(summary))
    else:
        for i, r in enumerate(rows):
            what = r.get("error") or f"{r['status']}, {r['iterations']} iterations"
            print(f"{i:5d}  COT {r['cot']:.5f}  {what}")
        print(
            f"{summary['converged']}/{summary['points']} converged, {summary['errors']} errors; "
            f"points in {args.out / 'points'}"
        )
    sys.stdout.flush()
    return 0 if not res.errors else 1
