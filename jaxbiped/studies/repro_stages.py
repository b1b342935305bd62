"""The computations behind `reproduce`, one function per study, returning plain data.

Every function takes concrete inputs (a `ReproConfig`, gait records) and
returns JSON-serialisable dicts and lists, so each stage's result can be
saved atomically and reloaded on a rerun. Gait records hold the knot
trajectory (`t`, `q`, `dq`, `u` as nested lists) and the solver status; a
failed solve is kept, marked ``converged: False``.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from .. import simulate as sim
from ..control import PFL, TVLQR, Reference
from ..gait import GaitSpec, multistart, optimize
from ..model import from_masses, paper_params
from .closed_loop import gain_study
from .optima import assess_optima, choose, optimum_record
from .repro_config import ReproConfig
from .sweep import sweep_gaits


def gait_spec(cfg: ReproConfig) -> GaitSpec:
    """The gait problem of the run (paper defaults at `cfg.knots`)."""
    return GaitSpec(knots=cfg.knots, exempt=cfg.exempt)


def gait_record(sol) -> dict:
    """A `GaitSolution` as plain data (status, COT, knot trajectory)."""
    return dict(
        masses=np.asarray(sol.params.masses).tolist(),
        status=sol.status,
        converged=sol.converged,
        iterations=int(sol.iterations),
        cot=float(sol.cot),
        cot_unregularised=float(sol.cot_unregularised),
        max_violation=float(sol.report.max_violation),
        solve_seconds=float(sol.solve_seconds),
        compile_seconds=float(sol.compile_seconds),
        t=np.asarray(sol.t).tolist(),
        q=np.asarray(sol.q).tolist(),
        dq=np.asarray(sol.dq).tolist(),
        u=np.asarray(sol.u).tolist(),
    )


def solve_set(cfg: ReproConfig, k: int):
    """Optimize the gait of paper set `k`; returns (record, GaitSolution)."""
    sol = optimize(paper_params(k), gait_spec(cfg))
    return gait_record(sol), sol


def multistart_set(cfg: ReproConfig, k: int) -> dict:
    """The multi-start search of paper set `k` (`cfg.starts` starts) with the closed loop
    of every distinct optimum over `cfg.gains`, and the optimum `choose` picks.

    Returns plain data: `per_start` rows, `optima` (COT, starts, traits, closed
    loop), `chosen` (its rank or None), `rule`, `chosen_gait` (a `gait_record`)
    and `chosen_closed` (its `gain_study` rows).
    """
    result = multistart(paper_params(k), gait_spec(cfg), starts=cfg.starts)
    ass = assess_optima(
        result, list(cfg.gains), walk_steps=cfg.warmup_steps, push_steps=cfg.push_steps
    )
    chosen, rule = choose(result, ass)
    return dict(
        per_start=result.per_start(),
        optima=[optimum_record(o, a) for o, a in zip(result.optima, ass, strict=True)],
        chosen=None if chosen is None else chosen.rank,
        rule=rule,
        chosen_gait=None if chosen is None else gait_record(chosen.solution),
        chosen_closed=[] if chosen is None else list(ass[chosen.rank].rows),
        solve_seconds=result.solve_seconds,
    )


def _arrays(rec):
    return (
        np.asarray(rec["t"]),
        np.asarray(rec["q"]),
        np.asarray(rec["dq"]),
        np.asarray(rec["u"])[: len(rec["t"]) - 1],
    )


def closed_loop(cfg: ReproConfig, rec: dict) -> list:
    """`gain_study` rows (lambda, simulated COT, push recovery) for one gait over `cfg.gains`."""
    t, q, dq, u = _arrays(rec)
    return gain_study(
        from_masses(rec["masses"]),
        t,
        q,
        dq,
        u,
        list(cfg.gains),
        warmup_steps=cfg.warmup_steps,
        push_steps=cfg.push_steps,
    )


def _concat_steps(res):
    """Samples of a `walk` result on one time axis: (t, energy, cumulative work) flat arrays."""
    ts, en = np.asarray(res.ts), np.asarray(res.energy)
    work = np.asarray(getattr(res, "work_samples", np.full_like(ts, np.nan)))
    dur, step_work = np.asarray(res.duration), np.asarray(res.work)
    t0 = np.concatenate([[0.0], np.cumsum(dur)[:-1]])
    w0 = np.concatenate([[0.0], np.cumsum(step_work)[:-1]])
    t_all, e_all, w_all = [], [], []
    for i in range(ts.shape[0]):
        ok = np.isfinite(ts[i])
        t_all.append(t0[i] + ts[i][ok])
        e_all.append(en[i][ok])
        w_all.append(w0[i] + work[i][ok])
    return np.concatenate(t_all), np.concatenate(e_all), np.concatenate(w_all)


def energy_traces(cfg: ReproConfig, rec: dict) -> list:
    """Fig. 8: mechanical energy and actuator work over time, PFL walks at `cfg.energy_gains`.

    One vmapped walk of `cfg.energy_steps` steps from the gait's first state.
    Returns one dict per gain: wn, t (s), energy (J), work (J, cumulative), fell, cot per step.
    """
    t, q, dq, u = _arrays(rec)
    params = from_masses(rec["masses"])
    ref = Reference(t=jnp.asarray(t), q=q, dq=dq, u=u)
    x0 = jnp.concatenate([jnp.asarray(q[0]), jnp.asarray(dq[0])])

    def one(wn):
        return sim.walk(params, PFL(ref, wn), x0, ref.t, cfg.energy_steps)

    res = jax.block_until_ready(jax.jit(jax.vmap(one))(jnp.asarray(cfg.energy_gains, float)))
    out = []
    for i, wn in enumerate(cfg.energy_gains):
        r = jax.tree_util.tree_map(lambda a, i=i: a[i], res)
        ts, en, w = _concat_steps(r)
        out.append(
            dict(
                wn=float(wn),
                t=ts.tolist(),
                energy=en.tolist(),
                work=w.tolist(),
                fell=bool(np.any(np.asarray(r.fell))),
                cot_per_step=np.asarray(r.cot).tolist(),
            )
        )
    return out


def steps_before_fall(fell) -> int | None:
    """Number of steps completed before the first fall, or None if the walk never fell."""
    fell = np.asarray(fell, bool)
    return int(np.argmax(fell)) if fell.any() else None


def lqr_walk(cfg: ReproConfig, rec: dict) -> dict:
    """Section IV-A: TVLQR about the optimum, walked `cfg.lqr_steps` steps from its first state."""
    t, q, dq, u = _arrays(rec)
    params = from_masses(rec["masses"])
    ref = Reference(t=jnp.asarray(t), q=q, dq=dq, u=u)
    ctrl = jax.jit(TVLQR.build)(ref, params)
    x0 = jnp.concatenate([jnp.asarray(q[0]), jnp.asarray(dq[0])])
    res = jax.block_until_ready(
        jax.jit(lambda x: sim.walk(params, ctrl, x, ref.t, cfg.lqr_steps))(x0)
    )
    fell = np.asarray(res.fell)
    return dict(
        steps=cfg.lqr_steps,
        steps_before_fall=steps_before_fall(fell),
        fell=fell.tolist(),
        step_duration=np.asarray(res.duration).tolist(),
        cot_per_step=np.asarray(res.cot).tolist(),
    )


def mass_sweep(cfg: ReproConfig, masses, anchor, out_dir=None, progress=True) -> dict:
    """Fig. 12: `sweep_gaits` over `masses` (P, 5), warm-started from the `anchor` GaitSolution.

    Points that fail from the warm start are re-solved cold (default guess, full
    continuation) in one more sweep; each point records which start it
    came from and keeps its final status (failed points stay, marked).
    """
    spec = gait_spec(cfg)
    sub = lambda name: None if out_dir is None else f"{out_dir}/{name}"  # noqa: E731
    warm = sweep_gaits(masses, spec, init=anchor, out_dir=sub("warm"), progress=progress)
    rows = [dict(r, start="warm") for r in warm.rows()]
    walls, compiles = [warm.wall_seconds], [warm.compile_seconds]
    failed = [int(i) for i in warm.failed]
    if failed:
        cold = sweep_gaits(
            [masses[i] for i in failed], spec, out_dir=sub("cold"), progress=progress
        )
        for j, i in enumerate(failed):
            if cold.converged[j] or not math.isfinite(rows[i]["cot"]):
                rows[i] = dict(cold.rows()[j], start="cold (warm start failed)")
            else:
                rows[i]["start"] = "warm (cold retry failed too)"
        walls.append(cold.wall_seconds)
        compiles.append(cold.compile_seconds)
    return dict(
        masses=[r["masses"] for r in rows],
        converged=[r["converged"] for r in rows],
        cot=[r["cot"] for r in rows],
        rows=rows,
        wall_seconds=float(sum(walls)),
        compile_seconds=float(sum(compiles)),
    )
