"""Closed-loop study of one gait against the PFL gain (paper section IV-B/C).

For each gain wn (one vmapped computation over the gains) and each hold mode:
the Poincare fixed point (after a warm-up walk), lambda, the simulated COT
and its ratio to the optimizer's COT, and for pushes of 10 N s at the hip,
the stance knee and the torso (applied at knot `push_knot` of the first step
from the fixed point): whether the robot recovers (walks `push_steps` steps
without falling and returns to within `recover_tol` of the fixed point) and
the geometric decay rate of the error, max_k (e_{k+1} / e_k) over the last
steps, to compare with lambda.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .. import simulate as sim
from .. import stability
from ..control import PFL, Reference


def gain_study(params, t, q, dq, u, gains, *, hold="still", warmup_steps=12, push_points=("hip", "knee", "torso"),
               push_impulse=10.0, push_knot=10, push_steps=12, recover_tol=1e-3):
    """Rows (one per gain) of lambda, simulated COT and push recovery. See module docstring."""
    ref = Reference(t=jnp.asarray(t), q=q, dq=dq, u=u, hold=hold)
    x0 = jnp.concatenate([jnp.asarray(q[0]), jnp.asarray(dq[0])])

    def one(wn):
        ctrl = PFL(ref, wn)
        fp = stability.fixed_point(params, ctrl, x0, ref.t, warmup_steps=warmup_steps)
        pushes = {}
        for point in push_points:
            push = sim.make_push(point, magnitude=push_impulse, knot=push_knot)
            w = sim.walk(params, ctrl, fp.fixed_point, ref.t, push_steps, push=push, push_step=0)
            err = jnp.max(jnp.abs(w.x_plus - fp.fixed_point), axis=1)
            pushes[point] = (jnp.any(w.fell), err)
        return fp, pushes

    fp, pushes = jax.jit(jax.vmap(one))(jnp.asarray(gains, dtype=float))
    rows = []
    for i, wn in enumerate(gains):
        row = {"wn": float(wn), "hold": hold, "lambda": float(fp.spectral_radius[i]),
               "fixed_point_found": bool(fp.converged[i]), "cot_sim": float(fp.step.cot[i]),
               "step_duration_s": float(fp.step.duration[i]),
               "step_length_m": float(fp.step.step_length[i])}
        for point, (fell, err) in pushes.items():
            e = np.asarray(err[i])
            recovered = bool((not bool(fell[i])) and np.isfinite(e[-1]) and e[-1] < recover_tol)
            ratios = e[2:] / e[1:-1] if e.size > 3 else np.array([np.nan])
            ok = np.isfinite(ratios) & (e[1:-1] > 1e-9)
            row[f"push_{point}_recovered"] = recovered
            row[f"push_{point}_decay"] = float(np.median(ratios[ok])) if ok.any() else float("nan")
        rows.append(row)
    return rows


def markdown_table(rows, cot_opt):
    """A Markdown table of `gain_study` rows."""
    points = sorted({k.split("_")[1] for r in rows for k in r if k.startswith("push_")})
    head = "| wn | hold | lambda | COT_sim | COT_sim / COT_opt | " + " | ".join(
        f"push {p} (decay)" for p in points) + " |"
    sep = "|" + "---|" * (5 + len(points))
    lines = [head, sep]
    for r in rows:
        push = " | ".join(
            f"{'recovered' if r[f'push_{p}_recovered'] else 'not recovered'} ({r[f'push_{p}_decay']:.2f})"
            for p in points)
        lam = f"{r['lambda']:.3f}" if r["fixed_point_found"] else f"{r['lambda']:.3f} (no fixed point)"
        lines.append(f"| {r['wn']:.0f} | {r['hold']} | {lam} | {r['cot_sim']:.4f} | "
                     f"{r['cot_sim'] / cot_opt:.2f} | {push} |")
    return "\n".join(lines)
