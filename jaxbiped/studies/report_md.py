"""The Markdown text of the reproduction report (pure: plain data in, a string out)."""

from __future__ import annotations

import math

from .closed_loop import markdown_table
from .repro_config import SETS, paper_table


def _f(x, fmt=".4f"):
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def table_ii(gaits) -> str:
    """Table II: our optimized COT beside the paper's, failed solves marked."""
    lines = [
        "| set | masses (kg) | status | iterations | our COT | unregularised | max violation | "
        "paper COT | ours / paper |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for k, (masses, paper) in paper_table().items():
        g = gaits[k]
        cot = _f(g["cot"]) if g["converged"] else f"({_f(g['cot'])}, failed)"
        ratio = _f(g["cot"] / paper, ".2f") if g["converged"] else "-"
        lines.append(
            f"| {k} | {'/'.join(f'{m:g}' for m in masses)} | {g['status']} | {g['iterations']} | "
            f"{cot} | {_f(g['cot_unregularised'])} | {_f(g['max_violation'], '.1e')} | "
            f"{paper} | {ratio} |"
        )
    return "\n".join(lines)


def sweep_table(sweep, link) -> str:
    """The points of one Fig. 12 sweep, failed ones included."""
    lines = [
        "| femur / tibia / torso (kg) | start | status | iterations | COT |",
        "|---|---|---|---|---|",
    ]
    for r in sweep["rows"]:
        m = r["masses"]
        cot = _f(r["cot"]) if r["converged"] else f"({_f(r['cot'])}, failed)"
        lines.append(
            f"| {m[0]:g} / {m[2]:g} / {m[4]:g} | {r['start']} | {r['status']} | "
            f"{r['iterations']} | {cot} |"
        )
    return (
        f"**{link} sweep** (solve {sweep['wall_seconds']:.0f} s, compile "
        f"{sweep['compile_seconds']:.0f} s)\n\n" + "\n".join(lines)
    )


def claims_table(claims) -> str:
    lines = ["| paper's claim | verdict | our numbers |", "|---|---|---|"]
    for c in claims:
        mark = {"reproduced": "**reproduced**", "not reproduced": "**not reproduced**"}.get(
            c.verdict, c.verdict
        )
        lines.append(f"| {c.text} | {mark} | {c.evidence} |")
    return "\n".join(lines)


def lqr_text(lqr, set_label) -> str:
    if not lqr:
        return "No LQR walk (no converged gait)."
    r = next(iter(lqr.values()))
    s = r["steps_before_fall"]
    outcome = (
        f"fell after {s} completed steps"
        if s is not None
        else f"did not fall in {r['steps']} steps"
    )
    durations = ", ".join(
        _f(d, ".3f") for d in r["step_duration"][: (s or r["steps"]) + (1 if s is not None else 0)]
    )
    return (
        f"TVLQR (frozen-time LQR at every knot, Q = diag(100 x5, 1 x5), R = 0.01 I, gains "
        f"interpolated between knots, U = U_ff - K(t)(x - x_nom(t))) about the optimum of {set_label}, "
        f"walked from the gait's first state: **{outcome}** (paper: falls after 3 to 6 steps). "
        f"Step durations (s): {durations}."
    )


def multistart_table(gaits, multi) -> str:
    """Best of K per set beside the single-start optimum, the spread of the optima and the choice."""
    lines = [
        "| set | single start COT | converged starts | distinct optima | best COT | "
        "COT of the optima (min .. max) | walking stably (own orbit) | chosen COT | "
        "chosen lambda on its orbit (best wn) |"
        " knee bent back (chosen) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for k in sorted(multi):
        m, g = multi[k], gaits[k]
        opt = m["optima"]
        ok = sum(r["accepted"] for r in m["per_start"])
        cots = [o["cot"] for o in opt]
        stable = sum(o["closed_loop"]["walks_stably"] for o in opt)
        single = _f(g["cot"]) if g["converged"] else f"failed ({g['status']})"
        if m["chosen"] is None:
            chosen = lam = knee = "-"
        else:
            c = opt[m["chosen"]]
            cl = c["closed_loop"]
            # lambda on the gait's own orbit only (where the record says which)
            own = cl.get("on_orbit", [True] * len(cl["lambda"]))
            pairs = [
                (x, wn)
                for x, wn, on in zip(cl["lambda"], cl["gains"], own, strict=True)
                if x is not None and on
            ]
            lams = [x for x, _ in pairs]
            best, wn = min(pairs) if pairs else (None, None)
            chosen = _f(c["cot"])
            lam = f"{best:.3f} ({wn:g})" if lams else "no fixed point on its orbit"
            knee = "yes" if c["traits"]["hyperextended"] else "no"
        spread = f"{_f(min(cots))} .. {_f(max(cots))}" if cots else "-"
        lines.append(
            f"| {k} | {single} | {ok}/{len(m['per_start'])} | {len(opt)} | "
            f"{_f(min(cots)) if cots else '-'} | {spread} | {stable} | {chosen} | {lam} | {knee} |"
        )
    return "\n".join(lines)


def claims_side_by_side(chosen, single) -> str:
    """The claims judged on the chosen optima, with the single-start verdicts beside them."""
    lines = [
        "| paper's claim | verdict (chosen optima) | verdict (single start) | our numbers (chosen) |",
        "|---|---|---|---|",
    ]
    for c, s in zip(chosen, single, strict=True):
        lines.append(f"| {c.text} | {c.verdict} | {s.verdict} | {c.evidence} |")
    return "\n".join(lines)


def build(
    cfg,
    spec_summary,
    gaits,
    closed,
    energy_set,
    lqr,
    femur,
    tibia,
    claims,
    figures,
    timing,
    multi=None,
    claims_chosen=None,
) -> str:
    """The whole report. `figures`: {name: relative path}; `timing`: dict of seconds and notes
    (`cpus`: the machine's core count, if known); `multi`: the `multistart_set` records by
    set and `claims_chosen` the claims judged on their chosen optima (both optional)."""
    out = ["# Reproduction of the paper's section IV (Talele and Byl)", ""]
    out += [
        f"Generated by `jaxbiped reproduce{' --quick' if timing.get('quick') else ''}`. "
        f"Grid: N = {cfg.knots} knots, wn = {', '.join(f'{g:g}' for g in cfg.gains)} rad/s, "
        f"{cfg.warmup_steps} warm-up steps before the fixed-point solve, {cfg.push_steps} steps "
        f"after each push, femur masses {list(cfg.femur_masses)} kg (tibia {cfg.fixed_tibia:g} kg), "
        f"tibia masses {list(cfg.tibia_masses)} kg (femur {cfg.fixed_femur:g} kg).",
        "",
    ]
    out += [
        f"Gait problem: {spec_summary}. No torque bound, friction cone or knee limit "
        "(the defaults of docs/formulation.md). Every gait starts from `jaxbiped.default_guess` with the "
        "default continuation; the problem has many local optima, so our COT values are those of "
        "the optima our solver reaches, not necessarily the paper's.",
        "",
    ]
    computed = sum(v for v in timing["stages"].values() if math.isfinite(v))
    out += [
        f"Compute time: {computed:.0f} s, the sum of the stage times below (this invocation: "
        f"{timing['total']:.0f} s; stages loaded from an earlier invocation: "
        f"{timing['loaded'] or 'none'}). The estimate printed up front for this grid: "
        f"{timing['expected']:.0f} s. Machine: {timing.get('cpus') or 'unknown'} CPU cores.",
        "",
    ]
    out += ["## Claims", "", claims_table(claims), ""]
    out += ["## Table II: optimized COT", "", table_ii(gaits), ""]
    if multi:
        out += [
            f"## Best of {cfg.starts} starts",
            "",
            f"Each set solved from the {cfg.starts} starts of `jaxbiped.gait.start_family` (seed 0; "
            "start 0 is the default guess of Table II), each through the full continuation. "
            "Converged starts (max violation <= 1e-8) are grouped into distinct optima by COT "
            "and joint-path distance; every optimum gets the closed loop above at each gain. "
            "Chosen: the lowest-COT optimum that walks stably (lambda < 1 at some gain, on its own "
            "orbit: step length and duration within 2 % of the gait's), or the "
            "lowest-COT optimum when none does.",
            "",
            multistart_table(gaits, multi),
            "",
        ]
        if claims_chosen:
            out += [
                "The paper's claims judged on the chosen optima, the single-start verdicts "
                "beside them (the mass sweeps and the LQR walk are the same in both):",
                "",
                claims_side_by_side(claims_chosen, claims),
                "",
            ]
        shown = [n for n in ("fig2", "fig3", "fig4", "fig5") if n in figures]
        if shown:
            out += ["Figs. 2-5: the chosen set-5 gait.", ""]
            out += [f"![{n}]({figures[n]})" for n in shown] + [""]
    out += [
        "## Closed loop (PFL, hold still): Figs. 7, 9, 10",
        "",
        "Per gain: a walk of the warm-up steps from the gait's first state, then Newton on the "
        "Poincare map from where it ended (lambda: spectral radius of its Jacobian), then "
        "10 N s forward pushes from that fixed point. The figures and claims use walking orbits "
        "only (fixed point found, forward step, COT > 0); Newton sometimes lands on orbits that "
        "step backwards (negative COT in the tables), which are shown here but not used.",
        "",
    ]
    for k in SETS:
        if not closed.get(k):
            out += [f"Set {k}: skipped (its gait solve failed).", ""]
            continue
        out += [
            f"**Set {k}** (COT_opt {gaits[k]['cot']:.4f})",
            "",
            markdown_table(closed[k], gaits[k]["cot"]),
            "",
        ]
    for name, cap in (("fig7", "Fig. 7"), ("fig9", "Fig. 9"), ("fig10", "Fig. 10")):
        if name in figures:
            out += [f"![{cap}]({figures[name]})", ""]
    out += ["## Fig. 8: energy over time", ""]
    if "fig8" in figures:
        out += [
            f"PFL walks of {energy_set} from the gait's first state. Work is the integral of "
            "sum |u_n q'_n| over the four actuators, cumulative over the steps.",
            "",
            f"![Fig. 8]({figures['fig8']})",
            "",
        ]
    else:
        out += ["Not produced (no converged gait).", ""]
    out += ["## LQR (section IV-A)", "", lqr_text(lqr, energy_set), ""]
    out += [
        "## Fig. 12: COT against leg masses",
        "",
        "`sweep_gaits` solves (one point per device on a CPU, one batch on an accelerator), "
        f"every point warm-started from the set-{cfg.sweep_anchor} optimum (primal and dual); "
        "points that fail from it are re-solved cold in a second sweep.",
        "",
        sweep_table(femur, "femur"),
        "",
        sweep_table(tibia, "tibia"),
        "",
    ]
    if "fig12" in figures:
        out += [f"![Fig. 12]({figures['fig12']})", ""]
    out += ["## Stage times", "", "| stage | seconds |", "|---|---|"]
    out += [f"| {n} | {_f(s, '.0f')} |" for n, s in timing["stages"].items()]
    return "\n".join(out) + "\n"
