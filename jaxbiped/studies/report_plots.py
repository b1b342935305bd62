"""Figures of the reproduction report (matplotlib; plain data in, one PNG out).

Each function takes the plain-data results of `repro_stages` (dicts keyed
by paper set), draws one figure, writes it to `path` and returns `path`.
Failed points are drawn hollow or left out with a note, never averaged in.
"""

from __future__ import annotations

import numpy as np

from ..plots import finish_figure, pyplot
from .claims import pareto_points, sweep_trend, walking_orbit

_COLORS = {1: "tab:blue", 2: "tab:orange", 3: "tab:green", 4: "tab:red", 5: "tab:purple"}


def _valid(rows):
    return [r for r in rows if walking_orbit(r)]


def cot_vs_wn(closed, gaits, path):
    """Fig. 7: simulated COT against wn per set (top), simulated / optimized COT (bottom)."""
    plt = pyplot()
    fig, (top, bot) = plt.subplots(2, 1, figsize=(6.4, 6.4), sharex=True)
    for k, rows in sorted(closed.items()):
        v = sorted(_valid(rows), key=lambda r: r["wn"])
        if not v:
            continue
        wn = [r["wn"] for r in v]
        cot = np.array([r["cot_sim"] for r in v])
        top.plot(wn, cot, "o-", color=_COLORS.get(k), label=f"set {k}")
        g = gaits[k]
        if g["converged"]:
            bot.plot(wn, cot / g["cot"], "o-", color=_COLORS.get(k), label=f"set {k}")
    top.set_ylabel("simulated COT")
    top.set_title("Fig. 7: COT of the PFL walk (Poincare fixed point) against wn")
    top.legend(fontsize=8, ncol=3)
    top.grid(alpha=0.3)
    bot.set_xlabel("wn (rad/s)")
    bot.set_ylabel("COT_sim / COT_opt")
    bot.grid(alpha=0.3)
    return _save(fig, path)


def energy_over_time(traces, set_label, path):
    """Fig. 8: actuator work (top) and mechanical energy (bottom) over time, one line per wn."""
    plt = pyplot()
    fig, (top, bot) = plt.subplots(2, 1, figsize=(6.4, 6.0), sharex=True)
    cmap = plt.get_cmap("viridis")
    for i, tr in enumerate(traces):
        c = cmap(i / max(len(traces) - 1, 1))
        lab = f"wn = {tr['wn']:g}" + (" (fell)" if tr["fell"] else "")
        top.plot(tr["t"], tr["work"], color=c, label=lab)
        bot.plot(tr["t"], tr["energy"], color=c, label=lab)
    top.set_ylabel("actuator work since start (J)")
    top.set_title(f"Fig. 8: energy over time, PFL walk, {set_label}")
    top.legend(fontsize=8)
    top.grid(alpha=0.3)
    bot.set_ylabel("mechanical energy (J)")
    bot.set_xlabel("time (s)")
    bot.grid(alpha=0.3)
    return _save(fig, path)


def lambda_vs_wn(closed, path):
    """Fig. 9: measured push-error decay against wn (hip, stance knee, torso) and the Poincare lambda."""
    plt = pyplot()
    points = ("hip", "knee", "torso")
    fig, axes = plt.subplots(1, len(points), figsize=(11, 3.8), sharey=True)
    for ax, p in zip(axes, points, strict=True):
        for k, rows in sorted(closed.items()):
            v = sorted(_valid(rows), key=lambda r: r["wn"])
            if not v:
                continue
            wn = [r["wn"] for r in v]
            decay = [r.get(f"push_{p}_decay", float("nan")) for r in v]
            ax.plot(wn, decay, "o-", color=_COLORS.get(k), label=f"set {k}")
            ax.plot(wn, [r["lambda"] for r in v], ":", color=_COLORS.get(k))
        ax.set_title(f"push at {'stance knee' if p == 'knee' else p}")
        ax.set_xlabel("wn (rad/s)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("rate of convergence lambda")
    axes[0].legend(fontsize=8, loc="best")
    fig.suptitle(
        "Fig. 9: push-error decay per step (solid) and Poincare lambda (dotted), 10 N s pushes"
    )
    fig.tight_layout(rect=(0, 0, 1, 0.93))
    return _save(fig, path)


def cot_vs_lambda(closed, path):
    """Fig. 10: simulated COT against lambda, one line per set sweeping wn; Pareto frontier marked."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    pts = pareto_points(closed)
    for k in sorted(closed):
        mine = sorted([p for p in pts if p[0] == k], key=lambda p: p[1])
        if not mine:
            continue
        ax.plot(
            [p[2] for p in mine], [p[3] for p in mine], "o-", color=_COLORS.get(k), label=f"set {k}"
        )
        ax.annotate(
            f"{mine[0][1]:g}",
            (mine[0][2], mine[0][3]),
            fontsize=7,
            xytext=(3, 3),
            textcoords="offset points",
        )
        ax.annotate(
            f"{mine[-1][1]:g}",
            (mine[-1][2], mine[-1][3]),
            fontsize=7,
            xytext=(3, 3),
            textcoords="offset points",
        )
    front = sorted([p for p in pts if p[4]], key=lambda p: p[2])
    if front:
        ax.plot([p[2] for p in front], [p[3] for p in front], "k--", lw=1, zorder=0)
        ax.scatter(
            [p[2] for p in front],
            [p[3] for p in front],
            s=140,
            facecolors="none",
            edgecolors="k",
            label="Pareto frontier",
        )
    ax.set_xlabel("lambda (Poincare spectral radius)")
    ax.set_ylabel("simulated COT")
    ax.set_title("Fig. 10: COT against rate of convergence (labels: wn at the line ends)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return _save(fig, path)


def cot_vs_leg_mass(femur, tibia, path):
    """Fig. 12: optimized COT against femur mass (top) and tibia mass (bottom); failed points hollow."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(6.0, 6.4))
    for ax, sweep, link in ((axes[0], femur, "femur"), (axes[1], tibia, "tibia")):
        col = {"femur": 0, "tibia": 2}[link]
        m = np.asarray(sweep["masses"], float)[:, col]
        cot = np.asarray(sweep["cot"], float)
        ok = np.asarray(sweep["converged"], bool)
        ax.plot(m[ok], cot[ok], "o", color="tab:purple", label="converged")
        if (~ok).any():
            ax.plot(
                m[~ok], cot[~ok], "o", mfc="none", color="tab:red", label="failed (last iterate)"
            )
        x, _, fit = sweep_trend(sweep, link)
        if fit is not None:
            xx = np.linspace(x.min(), x.max(), 2)
            ax.plot(xx, fit[0] * xx + fit[1], "k--", lw=1, label=f"fit, R^2 = {fit[2]:.2f}")
        ax.set_xlabel(f"{link} mass (kg), each leg")
        ax.set_ylabel("optimized COT")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_title("Fig. 12: COT as femur mass (top) or tibia mass (bottom) varies, total 70 kg")
    fig.tight_layout()
    return _save(fig, path)


def _save(fig, path):
    finish_figure(fig, str(path))
    return str(path)
