"""``jaxbiped codesign``: one weighted co-design run or a Pareto sweep. I/O only."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from ..distributed import add_executor_options, check_executor_options


def add_parser(sub) -> argparse.ArgumentParser:
    """Register the ``codesign`` sub-command on an argparse sub-parsers object."""
    p = sub.add_parser(
        "codesign", help="gradient-based co-design of femur/tibia mass and PFL gain wn"
    )
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--weight", type=float, default=None, help="w of w*COT_sim + (1-w)*lambda (default 0.5)"
    )
    g.add_argument(
        "--pareto",
        type=int,
        default=None,
        metavar="P",
        help="P weights from 1 to 0, each run from the last one's design",
    )
    g.add_argument(
        "--lambda-max",
        type=float,
        default=None,
        help="minimise COT_sim subject to lambda <= this (quadratic penalty)",
    )
    p.add_argument(
        "--init",
        type=float,
        nargs=3,
        default=(7.0, 3.0, 100.0),
        metavar=("FEMUR", "TIBIA", "WN"),
        help="start design (kg, kg, rad/s); default set 5, wn 100",
    )
    p.add_argument("--knots", type=int, default=12, help="intervals N of the gait (default 12)")
    p.add_argument(
        "--iterations", type=int, default=10, help="outer iterations per run (default 10)"
    )
    p.add_argument("--step", type=float, default=0.03, help="first step, fraction of the box width")
    p.add_argument(
        "--warmup",
        type=int,
        default=0,
        help="walk this many steps before the fixed-point solve (default 0: nominal orbit)",
    )
    p.add_argument(
        "--paper-gains",
        default="40:150:10",
        help="wn grid for the paper's five sets (start:stop:step), '' to skip",
    )
    p.add_argument(
        "--chains",
        type=int,
        default=None,
        metavar="C",
        help="with --pareto: C chains of contiguous weights, each from --init (default 1; "
        "with --workers N: N; with --scheduler: one per weight)",
    )
    add_executor_options(p, "the chains of weights (with --pareto)")
    p.add_argument("--out", type=Path, default=None, help="directory for JSON and the Pareto plot")
    p.add_argument("--json", action="store_true", help="print one JSON object at the end")
    p.set_defaults(func=run)
    return p


def _gains(text):
    import numpy as np

    if not text:
        return []
    parts = [float(v) for v in text.split(":")]
    if len(parts) == 1:
        return parts
    if len(parts) != 3 or parts[2] <= 0:
        raise ValueError(f"--paper-gains must be a number or start:stop:step, got {text!r}")
    return list(np.arange(parts[0], parts[1] + 1e-9, parts[2]))


def run(args) -> int:
    import shutil
    import sys

    import numpy as np

    from ..gait.spec import GaitSpec
    from ..io import atomic_write_bytes
    from .design import DesignBounds
    from .outer import CodesignOptions, Objective, codesign
    from .pareto import best_gain, dominance, paper_designs, pareto_front, plot_pareto

    if args.knots < 10:
        raise ValueError(f"--knots must be >= 10, got {args.knots}")
    if args.pareto is not None and args.pareto < 2:
        raise ValueError(f"--pareto needs at least 2 points, got {args.pareto}")
    if args.pareto is None and (
        args.chains is not None or args.workers is not None or args.scheduler is not None
    ):
        raise ValueError("--chains, --workers and --scheduler need --pareto (they run its chains)")
    check_executor_options(args)
    chains = args.chains
    if chains is None:
        chains = (
            1
            if args.workers is None and args.scheduler is None
            else args.pareto
            if args.scheduler is not None
            else min(args.workers, args.pareto or 1)
        )
    if args.pareto is not None and not 1 <= chains <= args.pareto:
        raise ValueError(f"--chains must be in [1, {args.pareto}] (--pareto), got {chains}")
    bounds = DesignBounds()
    init = bounds.check(args.init)
    gains = _gains(args.paper_gains)
    for wn in gains:
        if not bounds.wn_min <= wn <= bounds.wn_max:
            raise ValueError(
                f"--paper-gains: wn must be in [{bounds.wn_min}, {bounds.wn_max}], got {wn}"
            )
    exempt = 5 if args.knots >= 60 else max(1, round(5 * args.knots / 60))
    spec = GaitSpec(knots=args.knots, exempt=exempt)
    opts = CodesignOptions(iterations=args.iterations, step=args.step, warmup_steps=args.warmup)
    log = (
        (lambda *a, **k: print(*a, file=sys.stderr, flush=True))
        if args.json
        else (lambda *a, **k: print(*a, flush=True))
    )

    if args.pareto is not None:
        from ..distributed import executor as make_executor

        weights = list(np.linspace(1.0, 0.0, args.pareto))
        store = None if args.out is None else args.out / "pareto_chains"
        with make_executor(args.workers, args.scheduler) as ex:
            runs = pareto_front(
                weights,
                init,
                bounds,
                spec=spec,
                options=opts,
                chains=chains,
                executor=ex,
                store=store,
                print_fn=log,
            )
    else:
        obj = (
            Objective(weight=0.5 if args.weight is None else args.weight)
            if args.lambda_max is None
            else Objective(lambda_max=args.lambda_max)
        )
        weights = [obj.weight if obj.lambda_max is None else None]  # None: constrained run
        log(f"co-design of {obj.describe()}, N = {args.knots}, from {list(init)}")
        runs = [codesign(obj, init, bounds, spec=spec, options=opts, print_fn=log)]

    front = []
    for w, r in zip(weights, runs, strict=True):
        last = r.rows()[-1]
        front.append(
            last
            | {
                "weight": None if w is None else float(w),
                "lambda_max": args.lambda_max,
                "status": r.status,
                "outer_iterations": len(r.objective) - 1,
                "trials": r.trials,
                "seconds": r.seconds,
            }
        )
    paper_rows = (
        paper_designs(gains, spec=spec, bounds=bounds, warmup_steps=args.warmup, print_fn=log)
        if gains
        else []
    )
    best = best_gain(paper_rows)
    beats = dominance(front, best)
    out = {
        "knots": args.knots,
        "init": list(map(float, init)),
        "chains": chains if args.pareto is not None else None,
        "front": front,
        "paths": [r.rows() for r in runs],
        "paper": paper_rows,
        "paper_best_wn": best,
        "dominating_points": beats,
    }
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(
            args.out / "codesign.json", json.dumps(out, indent=2, default=float).encode()
        )
        if paper_rows or front:
            plot_pareto(front, paper_rows, best, args.out / "codesign_pareto.png")
            out["figure"] = str(args.out / "codesign_pareto.png")
        shutil.rmtree(args.out / "pareto_chains", ignore_errors=True)  # kept until now for a rerun
    if args.json:
        print(json.dumps(out, default=float))
        return 0
    print("\nco-designed points (final design of each run):")
    print("  weight  femur  tibia  torso     wn   COT_sim   lambda    status")
    for p in front:
        label = f"{p['weight']:6.3f}" if p["weight"] is not None else f"l<={p['lambda_max']:g}"
        print(
            f"  {label:>6} {p['femur_mass']:6.2f} {p['tibia_mass']:6.2f} {p['torso_mass']:6.2f} "
            f"{p['wn']:6.1f}  {p['cot_sim']:.5f}  {p['lambda']:.5f}  {p['status']}"
        )
    if best:
        print("paper sets at their best wn (min 0.5 COT_sim + 0.5 lambda over the grid):")
        for b in best:
            print(
                f"  set {b['set']}: wn {b['wn']:.0f}  COT_sim {b['cot_sim']:.5f}  lambda {b['lambda']:.5f}"
            )
        print(f"co-designed points beating every set in both COT_sim and lambda: {len(beats)}")
    if args.out is not None:
        print(f"wrote {args.out / 'codesign.json'}")
    return 0
