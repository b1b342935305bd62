"""Command line: ``jaxbiped optimize | model``. File I/O and printing only; no numerics."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .cache import enable_compilation_cache
from .distributed import add_executor_options, check_executor_options

#: Exit status when the work finished but `--out` could not take it: the results
#: went to a new temporary folder, which the error line names.
EXIT_RESCUED = 3


def _params_from_args(args):
    from . import model

    if args.masses is not None:
        return model.from_masses(args.masses), f"masses {args.masses}"
    return model.paper_params(args.set), f"paper set {args.set}"


def _add_mass_args(p):
    g = p.add_mutually_exclusive_group()
    g.add_argument("--set", type=int, default=5, help="paper mass set 1..5 (default 5)")
    g.add_argument(
        "--masses",
        type=float,
        nargs=5,
        metavar=("M1", "M2", "M3", "M4", "M5"),
        help="link masses in kg: stance femur, swing femur, stance tibia, swing tibia, torso",
    )


def _spec_from_args(args):
    from .gait import GaitSpec

    scheme = {"zoh": "trapezoid_zoh", "foh": "trapezoid_foh", "be": "backward_euler"}[args.hold]
    exempt = 5 if args.knots >= 60 else max(1, round(5 * args.knots / 60))
    return GaitSpec(
        duration=args.duration,
        stride=args.stride,
        knots=args.knots,
        exempt=exempt,
        scheme=scheme,
        cost=args.cost,
        friction=args.friction,
        knee_limit=args.knee_limit,
        torque_bound=args.torque_bound,
        torque_scale=args.torque_scale,
    )


def _cmd_model(args):
    import jax.numpy as jnp
    import numpy as np

    from . import model

    params, label = _params_from_args(args)
    q = jnp.array([np.pi + 0.2, np.pi - 0.2, -0.1, -0.3, 0.05])
    dq = jnp.array([0.5, -1.0, 0.3, 0.2, -0.1])
    u = jnp.zeros(4)
    summary = {
        "params": label,
        "total_mass_kg": float(params.total_mass),
        "q": q.tolist(),
        "dq": dq.tolist(),
        "mass_matrix_eigenvalues": np.linalg.eigvalsh(
            np.asarray(model.mass_matrix(q, params))
        ).tolist(),
        "ddq_unforced": np.asarray(model.forward_dynamics(q, dq, u, params)).tolist(),
        "stance_force_N": np.asarray(model.stance_force(q, dq, u, params)).tolist(),
        "swing_foot_m": np.asarray(model.swing_foot_position(q, params)).tolist(),
        "total_energy_J": float(model.total_energy(q, dq, params)),
    }
    if args.json:
        print(json.dumps(summary))
    else:
        for k, v in summary.items():
            print(f"{k:>24}: {v}")
    return 0


def _write_gait_outputs(sol, out: Path, figures: bool, animation: bool):
    import numpy as np

    from . import plots
    from .io import atomic_savez, atomic_write_json, package_versions
    from .reproducible import mode as reproducible_mode

    out.mkdir(parents=True, exist_ok=True)
    files = {}
    files["trajectory"] = atomic_savez(
        out / "gait.npz", t=sol.t, q=sol.q, dq=sol.dq, u=sol.u, cot=np.asarray(sol.cot)
    )
    meta = {
        "params": {
            "masses": np.asarray(sol.params.masses).tolist(),
            "lengths": np.asarray(sol.params.lengths).tolist(),
            "com": np.asarray(sol.params.com).tolist(),
            "inertia": np.asarray(sol.params.inertia).tolist(),
            "g": float(sol.params.g),
        },
        "spec": sol.spec.options_summary(),
        "solver": _summary(sol),
        "stages": [s.to_dict() for s in sol.stages],
        "versions": package_versions(),
        "numerics": reproducible_mode(),
    }
    files["metadata"] = atomic_write_json(out / "gait.json", meta)
    if figures:
        files["fig2"] = _save(plots.stick_figure, sol, out / "fig2_stick_figure.png")
        files["fig3"] = _save(plots.joint_angles, sol, out / "fig3_joint_angles.png")
        files["fig4"] = _save(plots.joint_velocities, sol, out / "fig4_joint_velocities.png")
        files["fig5"] = _save(plots.torques, sol, out / "fig5_torques.png")
    if animation:
        files["animation"] = Path(plots.gait_animation(sol, str(out / "gait.gif")))
    return {k: str(v) for k, v in files.items()}


def _save(fn, sol, path):
    fn(sol, path=str(path))
    return path


def _summary(sol) -> dict:
    r = sol.report
    return {
        "status": sol.status,
        "converged": sol.converged,
        "iterations": sol.iterations,
        "cot": sol.cot,
        "cot_unregularised": sol.cot_unregularised,
        "max_violation": r.max_violation,
        "kkt_residual": float(sol.result.kkt_residual),
        "solve_seconds": sol.solve_seconds,
        "compile_seconds": sol.compile_seconds,
        "min_clearance_m": r.min_clearance,
        "min_normal_force_N": r.min_normal_force,
        "periodicity_error": r.periodicity_error,
    }


#: `--continuation` choices: the keys of `jaxbiped.gait.CONTINUATIONS` (written
#: out so that building the parser imports no JAX; a test checks they agree)
CONTINUATION_NAMES = ("default", "soft", "no-u2")


def _continuation(args):
    from .gait import CONTINUATIONS

    return CONTINUATIONS[args.continuation]


def _cmd_optimize(args):
    from .gait import optimize
    from .io import load_trajectory, write_or_rescue

    enable_compilation_cache()
    params, label = _params_from_args(args)
    spec = _spec_from_args(args)
    init = None
    if args.init is not None:
        init = load_trajectory(args.init, knots=spec.knots, n_inputs=spec.n_inputs)
    if not args.json:
        print(
            f"optimizing one step for {label}: N={spec.knots}, scheme={spec.scheme}, "
            f"cost={spec.cost}, friction={spec.friction}, knee limit={spec.knee_limit}, "
            f"torque bound={spec.torque_bound}",
            flush=True,
        )

    # progress on stdout, or on stderr to keep --json's stdout one object
    def progress(line):
        print(f"  {line}", file=sys.stderr if args.json else sys.stdout, flush=True)

    if args.starts is None and (args.workers is not None or args.scheduler is not None):
        raise ValueError("--workers and --scheduler need --starts (they run the starts)")
    if args.lambda_max is not None:
        if args.starts is not None:
            raise ValueError("--lambda-max and --starts exclude each other")
        return _optimize_stable(args, params, label, spec, init, progress)
    if args.starts is not None:
        if init is not None:
            raise ValueError("--init and --starts exclude each other (the starts are the family's)")
        return _optimize_starts(args, params, label, spec, progress)
    sol = optimize(
        params,
        spec,
        init,
        continuation=_continuation(args),
        verbose=args.verbose,
        progress=progress,
    )
    summary = _summary(sol) | {
        "continuation": args.continuation,
        "stages": [s.to_dict() for s in sol.stages],
    }
    failure = None
    if args.out is not None:
        summary["files"], failure = write_or_rescue(
            lambda out: _write_gait_outputs(sol, out, not args.no_figures, not args.no_figures),
            args.out,
            "optimize",
        )
        if failure is not None:
            summary["write_error"] = failure
    if args.json:
        print(json.dumps(summary))
    else:
        print(sol.message())
        print(
            f"  COT {sol.cot:.5f} (unregularised {sol.cot_unregularised:.5f}); "
            f"max violation {sol.report.max_violation:.2e}; min clearance "
            f"{sol.report.min_clearance:+.4f} m; min normal force {sol.report.min_normal_force:.1f} N"
        )
        print(f"  solve {sol.solve_seconds:.2f} s, compile {sol.compile_seconds:.2f} s")
        for name, path in summary.get("files", {}).items():
            print(f"  wrote {name}: {path}")
    if failure is not None:
        print(f"jaxbiped optimize: error: {failure}", file=sys.stderr)
        return EXIT_RESCUED
    return 0 if sol.converged else 1


def _gain_interval(text: str, lo: float, hi: float):
    """'80' -> 80.0; '60:100' -> (60.0, 100.0); each within [lo, hi] rad/s."""
    try:
        vals = [float(v) for v in text.split(":")]
    except ValueError:
        raise ValueError(f"--wn must be a gain or lo:hi, got {text!r}") from None
    if len(vals) not in (1, 2) or (len(vals) == 2 and vals[0] > vals[1]):
        raise ValueError(
            f"--wn with --lambda-max must be a gain or lo:hi with lo <= hi, got {text!r}"
        )
    if any(not lo <= v <= hi for v in vals):
        raise ValueError(f"--wn must lie in [{lo:g}, {hi:g}] rad/s, got {text!r}")
    return vals[0] if len(vals) == 1 else tuple(vals)


def _optimize_stable(args, params, label, spec, init, progress):
    """`optimize --lambda-max L`: the stability-constrained gait, its walk,
    its 10 N s pushes and its push margins at the gain it ends on."""
    import math

    from .codesign.design import DesignBounds
    from .codesign.stable_gait import Stability, optimize_stable
    from .gait import optimize
    from .io import atomic_write_json, write_or_rescue
    from .studies.closed_loop import gain_study
    from .studies.push_margin import push_margins

    if not (math.isfinite(args.lambda_max) and args.lambda_max > 0):
        raise ValueError(f"--lambda-max must be a finite number > 0, got {args.lambda_max}")
    b = DesignBounds()
    wn = _gain_interval(args.wn or "60:100", b.wn_min, b.wn_max)
    stability = Stability(lambda_max=args.lambda_max, wn=wn)
    progress("the COT-optimal gait to start from")
    start = optimize(params, spec, init, continuation=_continuation(args), progress=progress)
    progress(f"start: {start.message()}")
    r = optimize_stable(params, spec, stability, start, progress=progress)
    sol = r.solution
    summary = {"params": label, **r.summary(), "solver": _summary(sol)}
    if math.isfinite(r.lam):
        n = spec.knots
        gait = (sol.t, sol.q, sol.dq, sol.u[:n])
        progress(f"closed loop at wn {r.wn:g}: a 20-step walk and 10 N s pushes")
        (row,) = gain_study(params, *gait, [r.wn], warmup_steps=20, push_steps=12)
        summary["walks_20_steps"] = not row["walk_from_nominal_fell"]
        summary["push_10Ns_recovered"] = {
            p: row[f"push_{p}_recovered"] for p in ("hip", "knee", "torso")
        }
        progress("push margins (bisection)")
        m = push_margins(params, *gait, [r.wn])
        summary["push_margins_Ns"] = {p: float(m.margins[0, j]) for j, p in enumerate(m.points)}
        summary["push_margin_rows"] = m.rows()
    failure = None
    if args.out is not None:

        def write(out):
            files = _write_gait_outputs(sol, out, not args.no_figures, False)
            files["stability"] = str(atomic_write_json(out / "stable.json", summary))
            return files

        summary["files"], failure = write_or_rescue(write, args.out, "optimize")
    if args.json:
        print(json.dumps(summary, default=float))
    else:
        print(
            f"stability-constrained gait, lambda <= {r.lambda_max:g}: {r.status} after "
            f"{len(r.history)} outer iterations ({r.seconds:.1f} s)"
        )
        print(
            f"  COT_opt {sol.cot:.5f} (start {start.cot:.5f}), COT_sim {r.cot_sim:.5f}, "
            f"lambda {r.lam:.4f} at wn {r.wn:.1f}; max violation {sol.report.max_violation:.2e}"
        )
        if "walks_20_steps" in summary:
            rec = summary["push_10Ns_recovered"]
            print(
                f"  walks 20 steps: {'yes' if summary['walks_20_steps'] else 'no'}; 10 N s pushes "
                "recovered: " + ", ".join(f"{p} {'yes' if v else 'no'}" for p, v in rec.items())
            )
            print(
                "  push margins (N s): "
                + ", ".join(f"{p} {v:.2f}" for p, v in summary["push_margins_Ns"].items())
            )
        for name, path in summary.get("files", {}).items():
            print(f"  wrote {name}: {path}")
    if failure is not None:
        print(f"jaxbiped optimize: error: {failure}", file=sys.stderr)
        return EXIT_RESCUED
    return 0 if r.converged else 1


def _optimum_record(opt, assessment) -> dict:
    from .studies.optima import optimum_record

    # the solve's own summary (status, iterations, report) beside the shared record
    return _summary(opt.solution) | optimum_record(opt, assessment)


def _optima_table(result, assessments, chosen) -> str:
    import numpy as np

    gains = assessments[0].gains if assessments else []
    head = (
        " rank  starts    COT     knee max  torso  peak |u|  swing     "
        + "  ".join(f"lam@{g:.0f}" for g in gains)
        + "  walks  pushes"
    )
    lines = [head]
    for o, a in zip(result.optima, assessments, strict=True):
        tr = o.traits
        lam = "  ".join(
            f"{x:6.3f}" if on else ("  off " if np.isfinite(x) else "   -  ")
            for x, on in zip(a.lam, a.on_orbit, strict=True)
        )
        pushes = sum(int(a.recovered[p].any()) for p in a.recovered)
        mark = "*" if chosen is not None and o.rank == chosen.rank else " "
        lines.append(
            f"{mark}{o.rank:4d}  {o.count:6d}  {o.cot:8.5f}  {tr.knee_max:+7.3f}  "
            f"{tr.torso_turns:+4d}  {tr.peak_torque:8.1f}  {tr.direction:9s}  {lam}  "
            f"{int(a.walks.sum())}/{a.walks.size}  {pushes}/{len(a.recovered)}"
        )
    lines.append(
        "lam@wn: lambda on the gait's own orbit; off: the closed loop settled on another "
        "orbit; -: no fixed point"
    )
    return "\n".join(lines)


def _optimize_starts(args, params, label, spec, progress):
    """`optimize --starts K`: the multi-start search and the closed loop of every optimum."""
    import numpy as np

    from . import plots
    from .distributed import executor as make_executor
    from .gait import multistart
    from .io import atomic_savez, atomic_write_json, write_or_rescue
    from .reproducible import mode as reproducible_mode
    from .studies.optima import assess_optima, choose

    gains = _parse_range(args.wn or "60:100:10")
    if args.starts < 1:
        raise ValueError(f"--starts must be >= 1, got {args.starts}")
    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    for name in ("walk_steps", "push_steps"):
        if getattr(args, name) < 1:
            raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(args, name)}")
    check_executor_options(args)
    with make_executor(args.workers, args.scheduler) as executor:
        result = multistart(
            params,
            spec,
            starts=args.starts,
            seed=args.seed,
            mode=args.mode,
            continuation=_continuation(args),
            executor=executor,
            progress=progress,
        )
        progress(
            f"closed loop of the {len(result.optima)} distinct optima at wn "
            + ", ".join(f"{g:g}" for g in gains)
        )
        assessments = assess_optima(
            result,
            gains,
            walk_steps=args.walk_steps,
            push_steps=args.push_steps,
            executor=executor,
        )
    chosen, rule = choose(result, assessments)
    summary = {
        "params": label,
        "starts": result.starts,
        "seed": result.seed,
        "mode": result.mode,
        "solve_seconds": result.solve_seconds,
        "compile_seconds": result.compile_seconds,
        "per_start": result.per_start(),
        "optima": [_optimum_record(o, a) for o, a in zip(result.optima, assessments, strict=True)],
        "chosen": None if chosen is None else chosen.rank,
        "rule": rule,
        "numerics": reproducible_mode(),
    }

    def write(out: Path) -> dict:
        files = {}
        for o in result.optima:
            s = o.solution
            files[f"optimum_{o.rank}"] = str(
                atomic_savez(
                    out / "optima" / f"{o.rank}.npz",
                    t=s.t,
                    q=s.q,
                    dq=s.dq,
                    u=s.u,
                    cot=np.asarray(s.cot),
                )
            )
            atomic_write_json(out / "optima" / f"{o.rank}.json", summary["optima"][o.rank])
        if chosen is not None:
            files |= _write_gait_outputs(
                chosen.solution, out, not args.no_figures, not args.no_figures
            )
        if assessments and not args.no_figures:
            scatter = out / "optima_cot_lambda.png"
            plots.optima_scatter(
                [o.cot for o in result.optima],
                [np.nanmin(a.lam) if np.isfinite(a.lam).any() else np.nan for a in assessments],
                [o.count for o in result.optima],
                [o.traits.hyperextended for o in result.optima],
                chosen=None if chosen is None else chosen.rank,
                path=str(scatter),
            )
            files["scatter"] = str(scatter)
        atomic_write_json(out / "optima.json", summary | {"files": files})
        return files

    failure = None
    if args.out is not None:
        summary["files"], failure = write_or_rescue(write, args.out, "optimize")
        if failure is not None:
            summary["write_error"] = failure
    if args.json:
        print(json.dumps(summary))
    else:
        ok = int(result.accepted.sum())
        print(
            f"{ok}/{result.starts} starts converged (max violation <= 1e-8), "
            f"{len(result.optima)} distinct optima; {result.solve_seconds:.1f} s of solves "
            f"({result.mode}), {result.compile_seconds:.1f} s compiling"
        )
        for r in result.per_start():
            if not r["accepted"]:
                print(
                    f"  start {r['start']}: {r['status']} after {r['iterations']} iterations "
                    f"(max violation {r['max_violation']:.1e})"
                )
        if result.optima:
            print(_optima_table(result, assessments, chosen))
        print(f"chosen: {'none' if chosen is None else f'optimum {chosen.rank}'}: {rule}")
        for name, path in summary.get("files", {}).items():
            print(f"  wrote {name}: {path}")
    if failure is not None:
        print(f"jaxbiped optimize: error: {failure}", file=sys.stderr)
        return EXIT_RESCUED
    return 0 if chosen is not None else 1


def _reference(args, t, traj):
    """The gait as a `Reference`, with the command's --hold and --interpolation."""
    import jax.numpy as jnp

    from .control import Reference

    return Reference(
        t=jnp.asarray(t),
        q=traj.q,
        dq=traj.dq,
        u=traj.u[: len(t) - 1],
        hold=args.hold,
        interpolation=args.interpolation,
    )


def _load_or_optimize_gait(args):
    """The gait to simulate: `--gait FILE` (its own time grid, and the optimizer's COT
    from the file or its metadata JSON), or optimized now for the chosen masses."""
    from .gait import GaitSpec, optimize
    from .io import load_gait

    params, label = _params_from_args(args)
    if args.gait is not None:
        t, traj, cot = load_gait(args.gait)
        return params, label, t, traj, cot
    sol = optimize(params, GaitSpec())
    if not sol.converged:
        raise ValueError(f"the gait optimization for {label} failed: {sol.message()}")
    return params, label, sol.t, sol.trajectory, sol.cot


def _step_record(res, i):
    import numpy as np

    return {
        "step": i,
        "duration_s": float(res.duration[i]),
        "step_length_m": float(res.step_length[i]),
        "cot": float(res.cot[i]),
        "work_J": float(res.work[i]),
        "normal_impulse_Ns": float(res.impulse[i][1]),
        "fell": bool(res.fell[i]),
        "touchdown": bool(res.touchdown[i]),
        "x_plus": np.asarray(res.x_plus[i]).tolist(),
    }


def _cmd_simulate(args):
    import jax
    import jax.numpy as jnp
    import numpy as np

    from . import simulate as sim
    from .control import PFL, TVLQR

    enable_compilation_cache()
    if args.wn <= 0:
        raise ValueError(f"--wn must be positive, got {args.wn}")
    if args.steps < 1:
        raise ValueError(f"--steps must be >= 1, got {args.steps}")
    params, label, t, traj, cot_opt = _load_or_optimize_gait(args)
    ref = _reference(args, t, traj)
    push = None
    if args.push is not None:
        if not 0.0 <= args.push_time < float(t[-1]):
            raise ValueError(
                f"--push-time must be in [0, T) = [0, {float(t[-1]):g}) s, got {args.push_time}"
            )
        push = sim.make_push(
            args.push,
            magnitude=args.push_impulse,
            direction=(np.cos(np.radians(args.push_angle)), np.sin(np.radians(args.push_angle))),
            time=args.push_time,
        )
    ctrl = PFL(ref, wn=args.wn) if args.controller == "pfl" else TVLQR.build(ref, params)
    x0 = jnp.concatenate([jnp.asarray(traj.q[0]), jnp.asarray(traj.dq[0])])
    run = jax.jit(lambda x: sim.walk(params, ctrl, x, ref.t, args.steps, push=push, push_step=0))
    res = jax.block_until_ready(run(x0))
    records = [_step_record(res, i) for i in range(args.steps)]
    summary = {
        "params": label,
        "controller": args.controller,
        "wn": args.wn,
        "hold": args.hold,
        "interpolation": args.interpolation,
        "push": None
        if push is None
        else {
            "point": args.push,
            "impulse_Ns": np.asarray(push.impulse).tolist(),
            "time_s": args.push_time,
            "step": 0,
        },
        "cot_optimized": cot_opt,
        "steps": records,
        "fell": bool(np.any(np.asarray(res.fell))),
    }
    if args.out is not None:
        from . import plots

        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        summary["files"] = {
            "angles": plots.walk_angles(res, ref, path=str(out / "sim_joint_angles.png")),
            "energy": plots.walk_energy(res, path=str(out / "sim_energy.png")),
            "stick_figure": plots.walk_stick_figure(
                res, params, path=str(out / "sim_stick_figure.png")
            ),
            "animation": plots.walk_gif(res, params, str(out / "sim_walk.gif")),
        }
    if args.json:
        print(json.dumps(summary))
    else:
        print(
            f"{args.controller.upper()} walk, {label}, wn={args.wn}, hold={args.hold}, push={args.push}"
        )
        print(" step  duration  length    COT    ratio   fell")
        for r in records:
            ratio = r["cot"] / cot_opt if cot_opt else float("nan")
            print(
                f" {r['step']:4d}  {r['duration_s']:.4f}  {r['step_length_m']:.4f}  {r['cot']:.4f}  "
                f"{ratio:6.3f}  {r['fell']}"
            )
        for name, path in summary.get("files", {}).items():
            print(f"  wrote {name}: {path}")
    return 0


def _parse_range(text: str):
    """'60:100:5' -> [60, 65, ..., 100]; '80' -> [80]."""
    import numpy as np

    parts = text.split(":")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"--wn must be a number or start:stop:step, got {text!r}") from None
    if len(vals) == 1:
        out = vals
    elif len(vals) == 3 and vals[2] > 0:
        out = list(np.arange(vals[0], vals[1] + 1e-9, vals[2]))
    else:
        raise ValueError(f"--wn must be a number or start:stop:step with step > 0, got {text!r}")
    if not out:
        raise ValueError(f"--wn start:stop:step gives no gains (stop < start?), got {text!r}")
    if any(v <= 0 for v in out):
        raise ValueError(f"--wn values must be positive, got {text!r}")
    return out


def _cmd_stability(args):
    import jax
    import jax.numpy as jnp
    import numpy as np

    from . import stability
    from .control import PFL

    enable_compilation_cache()
    gains = _parse_range(args.wn)
    params, label, t, traj, cot_opt = _load_or_optimize_gait(args)
    ref = _reference(args, t, traj)
    x0 = jnp.concatenate([jnp.asarray(traj.q[0]), jnp.asarray(traj.dq[0])])

    if args.warmup_steps < 0:
        raise ValueError(f"--warmup-steps must be >= 0, got {args.warmup_steps}")

    margin_kw = None
    if args.push_margin:
        from .studies.push_margin import check_options

        margin_kw = dict(
            max_impulse=args.max_impulse,
            tol=args.margin_tol,
            steps=args.margin_steps,
            push_time=args.push_time,
            recover_tol=args.recover_tol,
        )
        # before any simulation: bad options give the one-line error at once
        check_options(t, gains, **margin_kw, flag=True)

    def one(wn):
        return stability.fixed_point(
            params, PFL(ref, wn), x0, ref.t, warmup_steps=args.warmup_steps
        )

    res = jax.block_until_ready(jax.jit(jax.vmap(one))(jnp.asarray(gains)))
    rows = []
    for i, wn in enumerate(gains):
        rows.append(
            {
                "wn": float(wn),
                "lambda": float(res.spectral_radius[i]),
                "converged": bool(res.converged[i]),
                "cot_sim": float(res.step.cot[i]),
                "cot_ratio": float(res.step.cot[i] / cot_opt) if cot_opt else None,
                "step_duration_s": float(res.step.duration[i]),
                "step_length_m": float(res.step.step_length[i]),
                "eigenvalue_moduli": sorted(
                    np.abs(np.asarray(res.eigenvalues[i])).tolist(), reverse=True
                ),
                "fixed_point_residual": float(res.residual[i]),
            }
        )
    margins = None
    if margin_kw is not None:
        from .studies.push_margin import push_margins

        margins = push_margins(
            params,
            t,
            traj.q,
            traj.dq,
            traj.u[: len(t) - 1],
            gains,
            hold=args.hold,
            interpolation=args.interpolation,
            warmup_steps=args.warmup_steps,
            **margin_kw,
        )
    if args.json:
        out = {
            "params": label,
            "hold": args.hold,
            "warmup_steps": args.warmup_steps,
            "cot_optimized": cot_opt,
            "gains": rows,
        }
        if margins is not None:
            out["push_margins"] = {
                "impulse_unit": "N s",
                "direction": "forward",
                "max_impulse": margins.max_impulse,
                "tol": margins.tol,
                "steps": margins.steps,
                "push_time_s": margins.push_time,
                # JSON has no inf: null means "not falling is recovering"
                "recover_tol": margins.recover_tol if np.isfinite(margins.recover_tol) else None,
                "points": list(margins.points),
                "gains": margins.rows(),
            }
        print(json.dumps(out))
    else:
        print(
            f"Poincare stability of the PFL walk, {label}, hold={args.hold}, "
            f"Newton from the state after {args.warmup_steps} steps"
        )
        print("    wn   lambda   COT_sim   ratio  fixed point")
        for r in rows:
            ratio = f"{r['cot_ratio']:.3f}" if r["cot_ratio"] else "  -  "
            print(
                f" {r['wn']:5.1f}  {r['lambda']:.4f}  {r['cot_sim']:.5f}  {ratio}  "
                f"{'found' if r['converged'] else 'NOT found'} ({r['fixed_point_residual']:.1e})"
            )
        if margins is not None:
            print()
            print(_margin_table(margins))
    return 0


def _margin_table(m):
    """The push margins as text: one row per gain, one column per point."""
    back = f", max|x - x*| < {m.recover_tol:g} after them" if m.recover_tol < float("inf") else ""
    head = (
        f"Push margins (N s, forward, {m.push_time:g} s into the step from the fixed point; "
        f"recovered: no fall in {m.steps} steps{back}; "
        f"bisection on [0, {m.max_impulse:g}] to {m.tol:g}; '>=': the largest recovered)"
    )
    lines = [head, "    wn  " + "".join(f"{p:>10}" for p in m.points)]
    for i, wn in enumerate(m.gains):
        if not m.fixed_point_found[i]:
            cells = "".join(f"{'-':>10}" for _ in m.points)
            lines.append(f" {wn:5.1f}  {cells}  (no fixed point)")
            continue
        cells = "".join(
            f"{('>=' if m.saturated[i, j] else '') + f'{m.margins[i, j]:.2f}':>10}"
            for j in range(len(m.points))
        )
        lines.append(f" {wn:5.1f}  {cells}")
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="jaxbiped", description=__doc__)
    parser.add_argument(
        "--reproducible",
        action="store_true",
        help="the same bits on every x86-64 CPU with AVX, at some cost in speed "
        "(jaxbiped.reproducible; docs/reproducibility.md)",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("model", help="evaluate the model at a sample state and print a summary")
    _add_mass_args(p)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_model)

    p = sub.add_parser("optimize", help="optimize one walking step (paper section III-A)")
    _add_mass_args(p)
    p.add_argument("--cost", choices=("cot", "u2"), default="cot")
    p.add_argument(
        "--hold",
        choices=("zoh", "foh", "be"),
        default="zoh",
        help="zero-order hold trapezoid (default), first-order hold, backward Euler",
    )
    p.add_argument("--knots", type=int, default=60, help="intervals N (default 60)")
    p.add_argument("--duration", type=float, default=0.6, help="step duration T in s")
    p.add_argument("--stride", type=float, default=0.6, help="step length d in m")
    p.add_argument("--friction", type=float, default=None, help="friction coefficient (off)")
    p.add_argument("--knee-limit", action="store_true", help="forbid knee hyperextension")
    p.add_argument("--torque-bound", type=float, default=None, help="|u| bound in N m (off)")
    p.add_argument(
        "--torque-scale",
        type=float,
        default=1.0,
        help="the solver works in u / SCALE (default 1: unscaled); see GaitSpec",
    )
    p.add_argument("--init", type=Path, default=None, help=".npz with t, q, dq, u to start from")
    p.add_argument(
        "--continuation",
        choices=CONTINUATION_NAMES,
        default="default",
        help="stage schedule of the solve (jaxbiped.gait.CONTINUATIONS): default (u^2, then "
        "COT with eps^2 = 1 down to the spec's), soft (COT from eps^2 = 10), no-u2",
    )
    p.add_argument(
        "--starts",
        type=int,
        default=None,
        help="multi-start search from K starts of the seeded family (start 0 the default "
        "guess); prints the distinct optima with their closed loop, writes optima/, "
        "optima.json and the gait chosen by the rule (see docs)",
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the start family (default 0)")
    p.add_argument(
        "--lambda-max",
        type=float,
        default=None,
        help="minimise COT subject to the closed loop's lambda <= this at --wn "
        "(stability-constrained gait; see docs/stable_gaits.md)",
    )
    p.add_argument(
        "--wn",
        default=None,
        help="with --starts: PFL gains of the closed-loop check, start:stop:step "
        "(default 60:100:10); with --lambda-max: a gain, or lo:hi for a free gain "
        "(default 60:100)",
    )
    p.add_argument(
        "--walk-steps",
        type=int,
        default=10,
        help="with --starts: steps of the walk from each optimum's initial state (default 10)",
    )
    p.add_argument(
        "--push-steps",
        type=int,
        default=12,
        help="with --starts: steps walked after each 10 N s push (default 12)",
    )
    p.add_argument(
        "--mode",
        choices=("auto", "loop", "batch"),
        default="auto",
        help="with --starts: solve one after another, as a vmapped batch, or pick by "
        "backend (default: loop on CPU, batch elsewhere)",
    )
    add_executor_options(p, "the starts (with --starts) and the closed loop of their optima")
    p.add_argument(
        "--out", type=Path, default=None, help="directory for trajectory, metadata, figures"
    )
    p.add_argument("--no-figures", action="store_true", help="skip PNG figures and the GIF")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--verbose", action="store_true", help="print the solver iteration table")
    p.set_defaults(func=_cmd_optimize)

    p = sub.add_parser("simulate", help="closed-loop walk of an optimized gait")
    _add_mass_args(p)
    p.add_argument("--gait", type=Path, default=None, help=".npz gait (default: optimize now)")
    p.add_argument("--wn", type=float, default=80.0, help="PFL natural frequency (rad/s)")
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--controller", choices=("pfl", "lqr"), default="pfl")
    p.add_argument(
        "--hold",
        choices=("still", "torque"),
        default="still",
        help="reference past the nominal duration",
    )
    p.add_argument(
        "--interpolation",
        choices=("linear", "cubic"),
        default="linear",
        help="reference states between knots (default linear; torques are held)",
    )
    p.add_argument("--push", choices=("hip", "knee", "torso"), default=None)
    p.add_argument("--push-impulse", type=float, default=10.0, help="N s (default 10)")
    p.add_argument(
        "--push-angle",
        type=float,
        default=0.0,
        help="push direction in degrees from +x (forward); 90 is up (default 0)",
    )
    p.add_argument(
        "--push-time",
        type=float,
        default=0.1,
        help="s after the start of step 0 at which to push (default 0.1)",
    )
    p.add_argument("--out", type=Path, default=None)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser("stability", help="Poincare rate of convergence against the PFL gain")
    _add_mass_args(p)
    p.add_argument("--gait", type=Path, default=None, help=".npz gait (default: optimize now)")
    p.add_argument("--wn", default="60:100:5", help="gain or start:stop:step (default 60:100:5)")
    p.add_argument("--hold", choices=("still", "torque"), default="still")
    p.add_argument("--interpolation", choices=("linear", "cubic"), default="linear")
    p.add_argument(
        "--warmup-steps",
        type=int,
        default=12,
        help="steps walked from the gait's initial state before Newton starts, so it "
        "finds the orbit the walk settles on (0, or a walk that falls: the orbit "
        "nearest the nominal state)",
    )
    p.add_argument(
        "--push-margin",
        action="store_true",
        help="also find, per gain, the largest forward impulse at the hip, stance knee and "
        "torso that the walk recovers from (bisection, studies.push_margin)",
    )
    p.add_argument(
        "--max-impulse", type=float, default=40.0, help="N s, bisection's upper end (default 40)"
    )
    p.add_argument(
        "--margin-tol", type=float, default=0.25, help="N s, bracket width (default 0.25)"
    )
    p.add_argument(
        "--margin-steps", type=int, default=20, help="steps walked after the push (default 20)"
    )
    p.add_argument(
        "--push-time", type=float, default=0.1, help="s into the pushed step (default 0.1)"
    )
    p.add_argument(
        "--recover-tol",
        type=float,
        default=1e-3,
        help="max|x - x*| after the last step counted as recovered (default 1e-3; inf: "
        "no fall suffices)",
    )
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_cmd_stability)

    from .studies.reproduce import add_parser as _add_reproduce_parser

    _add_reproduce_parser(sub)

    from .codesign.cli import add_parser as _add_codesign_parser

    _add_codesign_parser(sub)
    from .studies.sweep_cli import add_parser as _add_sweep_parser

    _add_sweep_parser(sub)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.reproducible:
        # before anything compiles: XLA and OpenBLAS read the settings once
        from .reproducible import apply

        apply()
    try:
        if getattr(args, "out", None) is not None:
            # before any solve: a folder that cannot be written would lose it
            from .io import ensure_writable_dir

            ensure_writable_dir(args.out, "--out")
        return args.func(args)
    except ValueError as exc:
        print(f"jaxbiped {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
