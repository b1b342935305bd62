"""Pareto front of (COT_sim, lambda) by sweeping the weight, and the paper's
five designs on the same axes.

`pareto_front` runs `codesign` for each weight, each run warm-started
(design, gait, fixed point) from the previous run's result: one chain, or
several chains of contiguous weights side by side on an executor. `paper_designs`
evaluates the paper's mass sets over a grid of gains with the same metrics
(same spec, same fixed-point branch rule), and `best_gain` picks each set's
best wn. `dominance` says whether a co-designed point beats every set's best
point in both COT_sim and lambda.
"""

from __future__ import annotations

import jax
import numpy as np

from ..gait.optimize import optimize
from ..gait.solution import GaitSolution
from ..gait.spec import GaitSpec
from ..model import PAPER_MASS_SETS, from_masses
from .design import DesignBounds, design_metrics
from .outer import CodesignOptions, CodesignResult, Objective, codesign


def pareto_front(
    weights,
    init,
    bounds: DesignBounds = DesignBounds(),
    *,
    spec: GaitSpec,
    warm=None,
    options: CodesignOptions = CodesignOptions(),
    chains: int = 1,
    executor=None,
    store=None,
    verbose=True,
    print_fn=print,
) -> list[CodesignResult]:
    """`codesign` of ``w * COT_sim + (1 - w) * lambda`` for each w in `weights`
    (in the order given), each run starting from the previous run's result
    (design, gait, fixed point).

    `chains`: split the weights into this many contiguous blocks, each its own
    warm-started chain from `init` (and `warm`); independent, so they can run
    side by side on `executor` (a `concurrent.futures.Executor`; see
    `jaxbiped.distributed`). The first run of each block starts from `init`,
    not from its neighbour's result, so the front depends on `chains` (not on
    the executor: a block on a worker gives what it gives here). `store`: with
    an executor, a folder where each finished chain is kept at once, so a
    rerun after a crash runs only the chains not finished.

    Raises:
        ValueError: no weights, or `chains` not an integer in [1, len(weights)].
        RuntimeError: a chain raised on the executor.
    """
    weights = [float(w) for w in np.atleast_1d(np.asarray(weights, float))]
    if not weights:
        raise ValueError("weights must hold at least one weight")
    if (
        isinstance(chains, bool)
        or not isinstance(chains, (int, np.integer))
        or not 1 <= chains <= len(weights)
    ):
        raise ValueError(
            f"chains must be an integer in [1, {len(weights)}] (one per weight at most), "
            f"got {chains!r}"
        )
    blocks = [[float(w) for w in b] for b in np.array_split(np.asarray(weights), int(chains))]
    if chains == 1 and executor is None:
        return _chain(weights, init, bounds, spec, warm, options, verbose, print_fn)
    if executor is None:
        out = []
        for k, b in enumerate(blocks):
            if verbose:
                print_fn(f"== chain {k + 1}/{chains}: weights {b[0]:.3f} to {b[-1]:.3f} ==")
            out += _chain(b, init, bounds, spec, warm, options, verbose, print_fn)
        return out
    from ..distributed import map_calls, on_host

    # a task carries NumPy values, not device arrays
    host = warm.on_host() if isinstance(warm, GaitSolution) else on_host(warm)
    if verbose:
        print_fn(f"== {len(weights)} Pareto points in {chains} chains on the executor ==")
    args = [(b, np.asarray(init, float), bounds, spec, host, options) for b in blocks]
    runs = map_calls(_chain_on_host, args, executor=executor, store=store, unit="chain")
    return [r for block in runs for r in block]


def _chain(weights, init, bounds, spec, warm, options, verbose, print_fn):
    out, design, x_guess = [], np.asarray(init, float), None
    for i, w in enumerate(weights):
        if verbose:
            print_fn(f"== Pareto point {i + 1}/{len(weights)}: weight {w:.3f} ==")
        r = codesign(
            Objective(weight=w),
            design,
            bounds,
            warm=warm,
            spec=spec,
            x_guess=x_guess,
            options=options,
            verbose=verbose,
            print_fn=print_fn,
        )
        out.append(r)
        if r.status != "start_failed":
            design, warm, x_guess = r.design, r.final.gait, r.final.closed_loop.fixed_point
    return out


def _chain_on_host(weights, init, bounds, spec, warm, options) -> list[CodesignResult]:
    """One warm-started chain of `pareto_front` (quiet), its results with
    NumPy leaves: the task a worker runs for ``pareto_front(executor=...)``."""
    runs = _chain(weights, init, bounds, spec, warm, options, False, print)
    from ..distributed import on_host

    return [on_host(r) for r in runs]


def paper_designs(
    gains,
    *,
    spec: GaitSpec,
    bounds: DesignBounds = DesignBounds(),
    sets=(1, 2, 3, 4, 5),
    warmup_steps: int = 0,
    verbose=True,
    print_fn=print,
) -> list[dict]:
    """Rows (set, wn, COT_sim, lambda, COT*, converged) of the paper's mass sets
    over `gains` (rad/s), each set's gait optimized cold with `spec`."""
    rows = []
    for k in sets:
        m = np.asarray(PAPER_MASS_SETS[k], float)
        sol = optimize(from_masses(m), spec)
        if verbose:
            print_fn(f"set {k}: gait {sol.message()}")
        for wn in gains:
            d = np.array([m[0], m[2], float(wn)])
            row = {
                "set": k,
                "femur_mass": m[0],
                "tibia_mass": m[2],
                "torso_mass": m[4],
                "wn": float(wn),
                "gait_converged": sol.converged,
            }
            dm = None
            if sol.converged:
                try:
                    dm = jax.block_until_ready(
                        design_metrics(d, sol, bounds=bounds, warmup_steps=warmup_steps)
                    )
                except jax.errors.JaxRuntimeError:  # a runtime check inside the solvers fired
                    dm = None
            if dm is not None:
                row |= {
                    "cot_sim": float(dm.cot_sim),
                    "lambda": float(dm.lam),
                    "cot_opt": float(dm.cot_opt),
                    "converged": dm.converged,
                }
            else:
                row |= {
                    "cot_sim": float("nan"),
                    "lambda": float("nan"),
                    "cot_opt": float("nan"),
                    "converged": False,
                }
            if verbose:
                print_fn(
                    f"  set {k} wn {wn:6.1f}: COT_sim {row['cot_sim']:.5f} lambda "
                    f"{row['lambda']:.5f} {'ok' if row['converged'] else 'FAILED'}"
                )
            rows.append(row)
    return rows


def best_gain(rows, weight: float = 0.5) -> list[dict]:
    """Per set, the converged row minimising ``weight * COT_sim + (1 - weight) * lambda``."""
    best = {}
    for r in rows:
        if not r["converged"]:
            continue
        f = weight * r["cot_sim"] + (1 - weight) * r["lambda"]
        if r["set"] not in best or f < best[r["set"]][0]:
            best[r["set"]] = (f, r)
    return [best[k][1] for k in sorted(best)]


def dominance(front: list[dict], paper_best: list[dict]) -> list[dict]:
    """Front points with COT_sim and lambda both below every paper set's best point."""
    if not paper_best:
        return []
    cot = min(r["cot_sim"] for r in paper_best)
    lam = min(r["lambda"] for r in paper_best)
    return [p for p in front if p["cot_sim"] < cot and p["lambda"] < lam]


def plot_pareto(front: list[dict], paper_rows: list[dict], paper_best: list[dict], path):
    """COT_sim against lambda: the co-designed front, each paper set's wn sweep
    (thin line) and its best wn (marker). Writes `path` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.6))
    for k in sorted({r["set"] for r in paper_rows}):
        rs = [r for r in paper_rows if r["set"] == k and r["converged"]]
        if rs:
            (line,) = ax.plot(
                [r["lambda"] for r in rs], [r["cot_sim"] for r in rs], "-", lw=0.8, alpha=0.6
            )
            b = [r for r in paper_best if r["set"] == k]
            if b:
                ax.plot(
                    b[0]["lambda"],
                    b[0]["cot_sim"],
                    "s",
                    color=line.get_color(),
                    label=f"set {k} (best wn {b[0]['wn']:.0f})",
                )
    pts = sorted(front, key=lambda p: p["lambda"])
    if pts:
        ax.plot(
            [p["lambda"] for p in pts],
            [p["cot_sim"] for p in pts],
            "k*-",
            ms=9,
            label="co-designed",
        )
    vals = [(r["lambda"], r["cot_sim"]) for r in paper_rows if r["converged"]]
    vals += [(p["lambda"], p["cot_sim"]) for p in pts]
    if vals and all(a > 0 and c > 0 for a, c in vals):
        # lambda spans orders of magnitude (0.02 to 20 on the N = 60 front)
        ax.set_xscale("log")
        ax.set_yscale("log")
    ax.set_xlabel("lambda (largest Poincare eigenvalue modulus)")
    ax.set_ylabel("simulated COT per step")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
