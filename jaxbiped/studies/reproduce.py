"""`reproduce`: the paper's section-IV studies in one resumable run, and its report.

Stages (each saved atomically under ``out_dir/stages/`` and reloaded on a
rerun with the same grid; the mass sweeps also save point by point):

1. ``gait_set{k}``: the optimal gait of each paper mass set (Table II);
2. ``closed_loop_set{k}``: PFL gain study of each converged gait: Poincare
   lambda, simulated COT, 10 N s pushes at hip, stance knee, torso (Figs. 7,
   9, 10);
3. ``energy``: walks at a few gains, energy over time (Fig. 8);
4. ``lqr``: the TVLQR walk and the steps until it falls (section IV-A);
5. ``sweep_femur``, ``sweep_tibia``: gait sweeps over leg masses (`sweep_gaits`),
   warm-started from the anchor set's optimum (Fig. 12);
6. ``multistart_set{k}``: the multi-start search of each set (`ReproConfig.starts`
   starts) with the closed loop of every distinct optimum, and the optimum
   chosen by the rule of `jaxbiped.studies.optima.choose`.

Then the claims are checked (`claims.all_claims`) twice, on the single-start
optima (Table II) and on the chosen ones, and ``report.md`` is written with
its figures in ``out_dir/figures/`` (Figs. 2-5 of the chosen set-5 gait).
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

from .. import io, plots
from ..distributed import add_executor_options, check_executor_options
from ..model import from_masses
from . import claims as claims_mod
from . import report_md, report_plots
from . import repro_stages as stages
from .repro_config import SETS, ReproConfig, expected_seconds
from .repro_store import StageStore
from .repro_tasks import run_stages

__all__ = ["reproduce", "ReproConfig"]


def _stage_order() -> list:
    """The stage names in the order the in-process run computes them."""
    return (
        [f"gait_set{k}" for k in SETS]
        + [f"closed_loop_set{k}" for k in SETS]
        + [f"multistart_set{k}" for k in SETS]
        + ["energy", "lqr", "sweep_femur", "sweep_tibia"]
    )


def _anchor(cfg, gaits):
    """The set whose gait drives Fig. 8, the LQR walk and the sweeps: the anchor if it converged."""
    if gaits[cfg.sweep_anchor]["converged"]:
        return cfg.sweep_anchor
    ok = [k for k in SETS if gaits[k]["converged"]]
    return ok[0] if ok else None


def reproduce(
    out_dir,
    quick: bool = False,
    progress: bool = True,
    config: ReproConfig | None = None,
    executor=None,
):
    """Run the section-IV studies and write ``out_dir/report.md`` (figures in ``out_dir/figures``).

    `quick` selects `ReproConfig.quick()` (N = 20, three gains, three mass
    points); `config` overrides both. Finished stages found in `out_dir`
    with the same grid are loaded, not recomputed. `executor`: any
    `concurrent.futures.Executor` (`jaxbiped.distributed.local_pool`, a Dask
    client's ``get_executor()``) for the independent stages, the five gaits,
    then the closed loops and multi-start searches of the sets (`repro_tasks`);
    None runs every stage here, one after another. Returns a dict with the
    report path, the claims and the per-stage results.
    """
    cfg = config if config is not None else (ReproConfig.quick() if quick else ReproConfig.full())
    if not isinstance(cfg, ReproConfig):
        raise ValueError(f"config must be a ReproConfig, got {type(cfg).__name__}")
    out = Path(out_dir)
    store = StageStore(out, progress)
    expected = expected_seconds(cfg)
    store.log(
        f"grid N={cfg.knots}, {len(cfg.gains)} gains, "
        f"{len(cfg.femur_masses) + len(cfg.tibia_masses)} sweep points; expected about "
        f"{expected / 60:.0f} min on a 2-core machine (this one has {os.cpu_count()} cores; "
        f"less for stages already saved in {out})"
    )
    t0 = time.perf_counter()
    gait_key = cfg.key("knots", "exempt")

    solutions = {}

    def here(function, args):
        out = getattr(stages, function)(*args)
        if function != "solve_set":
            return out
        rec, solutions[args[1]] = out  # kept for the sweeps' warm start
        return rec

    def batch(name, items):
        """``{stage: result}`` of independent stages ``(stage, key, function, args)``:
        on the executor, or here one after another in the order given."""
        if executor is not None:
            return run_stages(store, name, items, executor, progress)
        return {n: store.run(n, key, lambda f=f, a=a: here(f, a)) for n, key, f, a in items}

    cl_key = cfg.key("knots", "exempt", "gains", "warmup_steps", "push_steps")
    ms_key = cl_key + cfg.key("starts")
    done = batch("gaits", [(f"gait_set{k}", gait_key, "solve_set", (cfg, k)) for k in SETS])
    gaits = {k: done[f"gait_set{k}"] for k in SETS}

    for k in SETS:
        if not gaits[k]["converged"]:
            store.log(f"closed_loop_set{k}: skipped, the gait solve failed ({gaits[k]['status']})")
    items = [
        (f"closed_loop_set{k}", cl_key, "closed_loop", (cfg, gaits[k]))
        for k in SETS
        if gaits[k]["converged"]
    ]
    items += [(f"multistart_set{k}", ms_key, "multistart_set", (cfg, k)) for k in SETS]
    done = batch("sets", items)
    closed = {k: done.get(f"closed_loop_set{k}", []) for k in SETS}
    multi = {k: done[f"multistart_set{k}"] for k in SETS}

    anchor = _anchor(cfg, gaits)
    energy, lqr = [], {}
    if anchor is not None:
        a_key = cfg.key("knots", "exempt", "sweep_anchor")
        energy = store.run(
            "energy",
            a_key + cfg.key("energy_gains", "energy_steps"),
            lambda: stages.energy_traces(cfg, gaits[anchor]),
        )
        lqr = {
            anchor: store.run(
                "lqr", a_key + cfg.key("lqr_steps"), lambda: stages.lqr_walk(cfg, gaits[anchor])
            )
        }

    def anchor_solution():
        if anchor is None:
            return None
        if anchor not in solutions:  # the gait stage was loaded from disk: re-solve (deterministic)
            store.log(f"re-solving set {anchor} for the sweeps' warm start")
            solutions[anchor] = stages.solve_set(cfg, anchor)[1]
        return solutions[anchor]

    sweeps = {}
    for link, masses in (("femur", cfg.femur_sweep()), ("tibia", cfg.tibia_sweep())):
        name = f"sweep_{link}"
        key = cfg.key(
            "knots", "exempt", "sweep_anchor", f"{link}_masses", "fixed_tibia", "fixed_femur"
        )
        sweeps[link] = store.run(
            name,
            key,
            lambda m=masses, n=name: stages.mass_sweep(
                cfg, m, anchor_solution(), out_dir=str(store.dir / f"{n}_points"), progress=progress
            ),
        )

    claims = claims_mod.all_claims(gaits, closed, sweeps["femur"], sweeps["tibia"], lqr)
    # the same claims judged on the optimum each set's multi-start search chose
    chosen_gaits = {
        k: m["chosen_gait"] or {**gaits[k], "converged": False} for k, m in multi.items()
    }
    chosen_closed = {k: m["chosen_closed"] for k, m in multi.items()}
    claims_chosen = claims_mod.all_claims(
        chosen_gaits, chosen_closed, sweeps["femur"], sweeps["tibia"], lqr
    )
    figures = _figures(out / "figures", gaits, closed, energy, anchor, sweeps)
    figures |= _chosen_figures(out / "figures", chosen_gaits.get(5))
    timing = dict(
        total=time.perf_counter() - t0,
        expected=expected,
        loaded=", ".join(store.loaded),
        # in the pipeline's order, whatever order an executor finished them in
        stages={n: store.seconds[n] for n in _stage_order() if n in store.seconds},
        quick=quick and config is None,
        cpus=os.cpu_count(),
    )
    spec = stages.gait_spec(cfg).options_summary()
    spec_text = (
        f"T = {spec['duration']} s, d = {spec['stride']} m, N = {spec['knots']}, "
        f"{spec['scheme']}, cost {spec['cost']} with eps^2 = {spec['eps2']}, clearance "
        f"{spec['clearance']} m except {spec['exempt']} knots at each end"
    )
    label = f"set {anchor}" if anchor is not None else "none"
    text = report_md.build(
        cfg,
        spec_text,
        gaits,
        closed,
        label,
        lqr,
        sweeps["femur"],
        sweeps["tibia"],
        claims,
        {k: f"figures/{Path(v).name}" for k, v in figures.items()},
        timing,
        multi=multi,
        claims_chosen=claims_chosen,
    )
    report = io.atomic_write_bytes(out / "report.md", text.encode())
    store.log(f"report written: {report}")
    return dict(
        report=str(report),
        claims=claims,
        gaits=gaits,
        closed_loop=closed,
        energy=energy,
        lqr=lqr,
        sweeps=sweeps,
        multistart=multi,
        claims_chosen=claims_chosen,
        config=cfg,
    )


def _figures(fig_dir, gaits, closed, energy, anchor, sweeps):
    fig_dir.mkdir(parents=True, exist_ok=True)
    figs = {}
    if any(closed.values()):
        figs["fig7"] = report_plots.cot_vs_wn(closed, gaits, fig_dir / "fig7_cot_vs_wn.png")
        figs["fig9"] = report_plots.lambda_vs_wn(closed, fig_dir / "fig9_lambda_vs_wn.png")
        figs["fig10"] = report_plots.cot_vs_lambda(closed, fig_dir / "fig10_cot_vs_lambda.png")
    if energy:
        figs["fig8"] = report_plots.energy_over_time(
            energy, f"set {anchor}", fig_dir / "fig8_energy.png"
        )
    figs["fig12"] = report_plots.cot_vs_leg_mass(
        sweeps["femur"], sweeps["tibia"], fig_dir / "fig12_cot_vs_leg_mass.png"
    )
    return figs


def _chosen_figures(fig_dir, rec):
    """The paper's Figs. 2-5 for a chosen gait record (none when the search found no optimum)."""
    if rec is None or not rec.get("converged"):
        return {}
    import types

    sol = types.SimpleNamespace(
        params=from_masses(rec["masses"]),
        t=np.asarray(rec["t"]),
        q=np.asarray(rec["q"]),
        dq=np.asarray(rec["dq"]),
        u=np.asarray(rec["u"]),
        cot=rec["cot"],
    )
    figs = {}
    for name, fn, file in (
        ("fig2", plots.stick_figure, "fig2_stick_figure_set5.png"),
        ("fig3", plots.joint_angles, "fig3_joint_angles_set5.png"),
        ("fig4", plots.joint_velocities, "fig4_joint_velocities_set5.png"),
        ("fig5", plots.torques, "fig5_torques_set5.png"),
    ):
        fn(sol, path=str(fig_dir / file))
        figs[name] = fig_dir / file
    return figs


def add_parser(sub):
    """Register ``jaxbiped reproduce [--quick] [--out DIR]`` on an argparse sub-parser set."""
    p = sub.add_parser("reproduce", help="run the paper's section-IV studies and write a report")
    p.add_argument(
        "--quick", action="store_true", help="reduced grid (N = 20, 3 gains, 3 mass points)"
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("reproduce_out"),
        help="directory for the report, figures and saved stages (default reproduce_out)",
    )
    add_executor_options(p, "the independent stages (gaits, closed loops, multi-starts)")
    p.set_defaults(func=_cmd_reproduce)
    return p


def _cmd_reproduce(args):
    from ..cache import enable_compilation_cache
    from ..distributed import executor as make_executor

    check_executor_options(args)
    enable_compilation_cache()  # before the pool starts: its workers use the same folder
    with make_executor(args.workers, args.scheduler) as executor:
        res = reproduce(args.out, quick=args.quick, executor=executor)
    print(f"report: {res['report']}")
    for c in res["claims"]:
        print(f"  [{c.verdict:>14}] {c.text}: {c.evidence}")
    sys.stdout.flush()
    return 0
