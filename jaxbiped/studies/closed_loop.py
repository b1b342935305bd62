"""Closed-loop study of one gait against the PFL gain (paper section IV-B/C).

For each gain wn (one jitted, vmapped computation over the gains):

- a walk of `warmup_steps` steps from the gait's own initial state (the
  simulated COT of each step, the first of which is the one comparable with
  the optimizer's, and whether it fell);
- the Poincare fixed point found by Newton from where that walk ended (from
  the nominal state if the walk fell), its lambda, and the simulated COT on
  that orbit;
- how the actuator work accrues within the fixed-point step: the fraction
  done in the first `early_fraction` of the nominal duration (the paper's
  "steep rise at the start");
- pushes of `push_impulse` N s (forward) at the hip, the stance knee and the
  torso `push_time` s into the first step from the fixed point, walked on
  for `push_steps` steps: whether it fell (and at which step), the error
  max|x_k - x*| after the last step, and the geometric decay rate of the error
  (median of e_{k+1} / e_k), to compare with lambda.

"Recovered" means: no fall and the error back below `recover_tol`.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import simulate as sim
from .. import stability
from ..control import PFL, Reference


def nominal_work_fraction(t, dq, u, fraction):
    """Fraction of the optimizer's actuator work sum |u_k dq_k| dt done by fraction * T.

    Knot data: `t` (N+1,) s, `dq` (N+1, 5) rad/s, `u` (N, 4) N m (zero-order hold,
    joint power averaged over each interval as the trapezoid rule does).
    """
    t, dq, u = np.asarray(t), np.asarray(dq), np.asarray(u)
    h = np.diff(t)
    w = h * np.sum(np.abs(u * 0.5 * (dq[:-1, :4] + dq[1:, :4])), axis=1)
    k = int(round(fraction * (len(t) - 1)))
    return float(np.sum(w[:k]) / np.sum(w))


def _study_one(
    params,
    ref,
    x0,
    gains,
    push_impulse,
    push_time,
    k_early,
    *,
    warmup_steps,
    push_steps,
    push_points,
):
    # The gait, masses and push enter as arguments, not closed-over constants, so
    # one compilation serves every gait of the same knot count (and hold).
    def one(wn):
        ctrl = PFL(ref, wn)
        w0 = sim.walk(params, ctrl, x0, ref.t, warmup_steps)
        # Newton from where the walk ended (near the orbit it settles on), or
        # from the nominal state if it fell (the orbit nearest the optimum)
        start = jnp.where(jnp.any(w0.fell), x0, w0.x_plus[-1])
        fp = stability.fixed_point(params, ctrl, start, ref.t)
        early = fp.step.work_samples[k_early] / fp.step.work

        # the point is data: the pushes at all points are one vmapped walk
        def pushed(point):
            push = sim.make_push(point, magnitude=push_impulse, time=push_time)
            w = sim.walk(params, ctrl, fp.fixed_point, ref.t, push_steps, push=push, push_step=0)
            return w.fell, jnp.max(jnp.abs(w.x_plus - fp.fixed_point), axis=1)

        fell, err = jax.vmap(pushed)(jnp.asarray([sim.PUSH_POINTS.index(p) for p in push_points]))
        pushes = {p: (fell[j], err[j]) for j, p in enumerate(push_points)}
        return w0, fp, early, pushes

    return jax.vmap(one)(gains)


_study_batch = eqx.filter_jit(_study_one)


@eqx.filter_jit
def _study_many(params, refs, x0s, gains, push_impulse, push_time, k_early, **static):
    # the static options stay out of vmap's reach
    def one(ref, x0):
        return _study_one(params, ref, x0, gains, push_impulse, push_time, k_early, **static)

    return jax.vmap(one)(refs, x0s)


def gain_study(
    params,
    t,
    q,
    dq,
    u,
    gains,
    *,
    hold="still",
    warmup_steps=12,
    push_points=("hip", "knee", "torso"),
    push_impulse=10.0,
    push_time=0.1,
    push_steps=12,
    recover_tol=1e-3,
    early_fraction=0.1,
):
    """Rows (one per gain, JSON-ready dicts). See the module docstring.

    `t` (N+1,) s, `q`, `dq` (N+1, 5), `u` (N, 4): the optimized gait.
    """
    ref = Reference(t=jnp.asarray(t), q=q, dq=dq, u=u, hold=hold)
    x0 = jnp.concatenate([jnp.asarray(q[0]), jnp.asarray(dq[0])])
    k_early = int(round(early_fraction * ref.knots)) - 1  # sample index of t_{round(f N)}
    w0, fp, early, pushes = _study_batch(
        params,
        ref,
        x0,
        jnp.asarray(gains, dtype=float),
        jnp.asarray(push_impulse, float),
        jnp.asarray(push_time, float),
        jnp.asarray(k_early),
        warmup_steps=warmup_steps,
        push_steps=push_steps,
        push_points=tuple(push_points),
    )
    return _rows(gains, (w0, fp, early, pushes), hold, early_fraction, recover_tol)


def gain_study_many(
    params,
    t,
    qs,
    dqs,
    us,
    gains,
    *,
    hold="still",
    warmup_steps=12,
    push_points=("hip", "knee", "torso"),
    push_impulse=10.0,
    push_time=0.1,
    push_steps=12,
    recover_tol=1e-3,
    early_fraction=0.1,
    vectorize=None,
    executor=None,
):
    """`gain_study` of G gaits of one knot grid.

    With `vectorize`, one jitted computation `vmap`ped over the gaits and the
    gains (G padded to a power of two, so that a few compilations serve every
    G); else `gain_study` of one gait after another, all through one compiled
    program. Default: `vmap` on an accelerator, one after another on a CPU
    (under `vmap` every gait waits for the slowest one's Newton iterations and
    integrator steps, and an optimum far from walking runs all 30 Newton steps;
    on a CPU a batch adds no width to pay for that).

    `executor`: a `concurrent.futures.Executor` (`jaxbiped.distributed`): each
    gait's `gain_study` is a task on it (`distributed.map_calls`), the rows
    the same as one after another here.

    `t` (N+1,) s; `qs`, `dqs` (G, N+1, 5), `us` (G, N, 4). Returns G lists of rows.

    Raises:
        ValueError: `vectorize=True` with an executor.
        RuntimeError: a gait's study raised on the executor.
    """
    kw = dict(
        hold=hold,
        warmup_steps=warmup_steps,
        push_points=push_points,
        push_impulse=push_impulse,
        push_time=push_time,
        push_steps=push_steps,
        recover_tol=recover_tol,
        early_fraction=early_fraction,
    )
    if executor is not None:
        if vectorize:
            raise ValueError("vectorize=True runs here: give vectorize or executor, not both")
        from ..distributed import map_calls, on_host

        host = on_host(params)
        t, gains = np.asarray(t, float), np.asarray(gains, float)
        calls = [
            (host, t, np.asarray(q), np.asarray(dq), np.asarray(u), gains)
            for q, dq, u in zip(qs, dqs, us, strict=True)
        ]
        return map_calls(gain_study, calls, kw, executor=executor, unit="gait")
    if vectorize is None:
        vectorize = jax.default_backend() != "cpu"
    if not vectorize:
        return [
            gain_study(params, t, q, dq, u, gains, **kw)
            for q, dq, u in zip(qs, dqs, us, strict=True)
        ]
    qs, dqs, us = (jnp.asarray(a, float) for a in (qs, dqs, us))
    G = qs.shape[0]
    pad = 1 << max(0, (G - 1).bit_length())  # copies of the last gait, dropped below
    qs, dqs, us = (jnp.concatenate([a, jnp.repeat(a[-1:], pad - G, 0)]) for a in (qs, dqs, us))
    t = jnp.broadcast_to(jnp.asarray(t, float), (pad, qs.shape[1]))
    refs = Reference(t=t, q=qs, dq=dqs, u=us, hold=hold)
    x0s = jnp.concatenate([qs[:, 0], dqs[:, 0]], axis=1)
    k_early = int(round(early_fraction * (qs.shape[1] - 1))) - 1
    out = _study_many(
        params,
        refs,
        x0s,
        jnp.asarray(gains, dtype=float),
        jnp.asarray(push_impulse, float),
        jnp.asarray(push_time, float),
        jnp.asarray(k_early),
        warmup_steps=warmup_steps,
        push_steps=push_steps,
        push_points=tuple(push_points),
    )
    return [
        _rows(
            gains,
            jax.tree_util.tree_map(lambda a, g=g: a[g], out),
            hold,
            early_fraction,
            recover_tol,
        )
        for g in range(G)
    ]


def _rows(gains, out, hold, early_fraction, recover_tol):
    """JSON-ready rows (one per gain) from one gait's `_study_one` output."""
    w0, fp, early, pushes = out
    rows = []
    for i, wn in enumerate(gains):
        walk_fell = np.asarray(w0.fell[i])
        row = {
            "wn": float(wn),
            "hold": hold,
            "lambda": float(fp.spectral_radius[i]),
            "fixed_point_found": bool(fp.converged[i]),
            "fixed_point_residual": float(fp.residual[i]),
            "cot_sim": float(fp.step.cot[i]),
            "step_duration_s": float(fp.step.duration[i]),
            "step_length_m": float(fp.step.step_length[i]),
            "early_work_fraction": float(early[i]),
            "walk_from_nominal_fell": bool(walk_fell.any()),
            "early_fraction": early_fraction,
            # steps after a fall carry meaningless numbers
            "walk_from_nominal_cot": [
                None if f else float(c)
                for f, c in zip(walk_fell, np.asarray(w0.cot[i]), strict=True)
            ],
            "walk_from_nominal_duration_s": np.asarray(w0.duration[i]).tolist(),
        }
        for point, (fell, err) in pushes.items():
            f, e = np.asarray(fell[i]), np.asarray(err[i])
            fell_any = bool(f.any())
            recovered = bool(not fell_any and np.isfinite(e[-1]) and e[-1] < recover_tol)
            ratios = e[2:] / e[1:-1] if e.size > 3 else np.array([np.nan])
            ok = np.isfinite(ratios) & (e[1:-1] > 1e-9) & ~f[2:]
            row[f"push_{point}_fell_at_step"] = int(np.argmax(f)) if fell_any else None
            row[f"push_{point}_final_error"] = float(e[-1]) if not fell_any else None
            row[f"push_{point}_recovered"] = recovered
            row[f"push_{point}_decay"] = float(np.median(ratios[ok])) if ok.any() else float("nan")
        rows.append(row)
    return rows


def _push_cell(r, p):
    if r[f"push_{p}_fell_at_step"] is not None:
        return f"fell (step {r[f'push_{p}_fell_at_step']})"
    word = "recovered" if r[f"push_{p}_recovered"] else "no fall"
    return f"{word}, err {r[f'push_{p}_final_error']:.0e} (decay {r[f'push_{p}_decay']:.2f})"


def markdown_table(rows, cot_opt):
    """A Markdown table of `gain_study` rows; `cot_opt` the optimizer's COT. Steps are
    numbered from 0; a negative step COT means the swing foot touched down behind
    the stance foot (a stumble the fall rules do not count)."""
    points = [k[len("push_") : -len("_recovered")] for k in rows[0] if k.endswith("_recovered")]
    head = (
        "| wn | hold | walk from the nominal state | lambda | COT_sim (orbit) | orbit / COT_opt | "
        f"orbit: work in first {100 * rows[0]['early_fraction']:.0f} % of T | "
        "COT_sim step 0 | step 0 / COT_opt | " + " | ".join(f"push {p}" for p in points) + " |"
    )
    sep = "|" + "---|" * (9 + len(points))
    lines = [head, sep]
    for r in rows:
        found = r["fixed_point_found"]
        lam = f"{r['lambda']:.3f}" if found else "no fixed point"
        cots = r["walk_from_nominal_cot"]  # None from the step that fell on
        walk = (
            f"fell in step {cots.index(None)}" if None in cots else f"no fall in {len(cots)} steps"
        )
        back = [
            i for i, c in enumerate(cots) if c is not None and c < 0
        ]  # touchdown behind the stance foot
        walk += f" (steps back from step {back[0]})" if back else ""
        c1 = r["walk_from_nominal_cot"][0]
        c1 = float("nan") if c1 is None else c1
        # pushes start from the fixed point: without one they mean nothing
        push = " | ".join(_push_cell(r, p) if found else "-" for p in points)
        orbit = (
            (
                f"{r['cot_sim']:.4f} | {r['cot_sim'] / cot_opt:.2f} | "
                f"{100 * r['early_work_fraction']:.0f} %"
            )
            if found
            else "- | - | -"
        )
        lines.append(
            f"| {r['wn']:.0f} | {r['hold']} | {walk} | {lam} | {orbit} | {c1:.4f} | "
            f"{c1 / cot_opt:.2f} | {push} |"
        )
    return "\n".join(lines)
