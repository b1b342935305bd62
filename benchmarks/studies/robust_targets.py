"""The stability-constrained gaits against the walking optima of the multi-start search.

Reads two results files, computes nothing new: `stable_gaits.json` (each
paper set's gait of least COT with lambda <= 0.5 at a gain in 60..100, its
closed loop at that gain) and `multistart.json` (the distinct optima of 16
starts of the same seeded family, each in closed loop at wn = 60, 70, ...,
100). For each set:

- the constrained gait's lambda, gain, 10 N s pushes recovered (hip, stance
  knee, torso) and COT_sim;
- the lowest COT_sim among the multi-start optima that walk forward: a walk
  that does not fall (`walks`) and covers positive distance (COT_sim > 0;
  some optima walk backwards, whose COT_sim is negative), at any gain;
- their ratio, and the two comparisons the robust-gait targets ask for: a
  gait with lambda <= 0.5 that recovers from all three pushes at a COT_sim at
  most 1.15x that lowest one, and a constrained COT_sim below it.

    python -m benchmarks robust_targets
"""

from __future__ import annotations

import json
from pathlib import Path

from ..tables import fmt, md_table

NAME = "robust_targets"
COMPARES = (
    "Each paper set's stability-constrained gait (`stable_gaits.json`) against the multi-start "
    "optima that walk forward (`multistart.json`): lambda, pushes recovered, COT_sim, and its "
    "ratio to the lowest walking COT_sim of the search."
)
FULL = {"results_dir": "results"}
QUICK = {"results_dir": "results/quick"}

#: largest COT_sim ratio to the best walking multi-start optimum the target allows
RATIO = 1.15


def _load(folder: Path, name: str):
    path = folder / f"{name}.json"
    if not path.exists():
        raise FileNotFoundError(
            f"{path} is missing: run `python -m benchmarks {name}` first (same mode)"
        )
    data = json.loads(path.read_text())
    return data.get("results", data), data.get("metadata", {})


def lowest_walking(optima):
    """(COT_sim, wn, rank, COT) of the lowest forward walk among `optima`, or None."""
    best = None
    for o in optima:
        for wn, cot_sim, walks in zip(o["gains"], o["cot_sim"], o["walks"], strict=True):
            if walks and cot_sim is not None and cot_sim > 0:
                if best is None or cot_sim < best[0]:
                    best = (cot_sim, wn, o["rank"], o["cot"])
    return best


def run(results_dir):
    folder = Path(__file__).resolve().parents[1] / results_dir
    stable, stable_meta = _load(folder, "stable_gaits")
    search, search_meta = _load(folder, "multistart")
    by_set = {s["set"]: s for s in search["sets"]}
    rows = []
    for s in stable["sets"]:
        row = {"set": s["set"]}
        g = s.get("constrained")
        ref = lowest_walking(by_set[s["set"]]["jaxbiped"]["optima"]) if s["set"] in by_set else None
        if ref is not None:
            row["walking_optimum"] = {
                "cot_sim": ref[0],
                "wn": ref[1],
                "rank": ref[2],
                "cot": ref[3],
            }
        if g is not None:
            pushes = g["push_10Ns_recovered"]
            row["constrained"] = {
                "lambda": g["lambda"],
                "wn": s["wn"],
                "cot_opt": g["cot_opt"],
                "cot_sim": g["cot_sim"],
                "walks": g["walks"],
                "pushes_recovered": sum(map(bool, pushes.values())),
            }
            if ref is not None:
                c = row["constrained"]
                ratio = c["cot_sim"] / ref[0]
                row["ratio"] = ratio
                row["meets_first_target"] = bool(
                    c["lambda"] <= stable["lambda_max"]
                    and c["walks"]
                    and c["pushes_recovered"] == len(pushes)
                    and ratio <= RATIO
                )
                row["below_every_walking_optimum"] = bool(c["walks"] and ratio < 1.0)
        rows.append(row)
    return {
        "lambda_max": stable["lambda_max"],
        "wn_range": stable["wn_range"],
        "multistart_gains": search["gains"],
        "ratio_allowed": RATIO,
        "sources": {
            "stable_gaits": stable_meta.get("results_commit") or stable_meta.get("commit"),
            "multistart": search_meta.get("results_commit") or search_meta.get("commit"),
        },
        "sets": rows,
    }


def table(res):
    rows = []
    for r in res["sets"]:
        c, w = r.get("constrained"), r.get("walking_optimum")
        rows.append(
            (
                r["set"],
                "-" if c is None else f"{fmt(c['lambda'], 3)} at wn {c['wn']:.0f}",
                "-" if c is None else f"{c['pushes_recovered']}/3",
                "-" if c is None else fmt(c["cot_sim"], 4),
                "none"
                if w is None
                else f"{fmt(w['cot_sim'], 4)} (optimum {w['rank']}, wn {w['wn']:.0f})",
                fmt(r["ratio"], 4) if "ratio" in r else "-",
                "yes" if r.get("meets_first_target") else "no",
                "yes" if r.get("below_every_walking_optimum") else "no",
            )
        )
    return (
        f"Constrained: lambda <= {res['lambda_max']:g}, wn in {res['wn_range'][0]:g}.."
        f"{res['wn_range'][1]:g}. Walking optima: those of the multi-start search that walk "
        f"forward at some wn in {', '.join(f'{g:g}' for g in res['multistart_gains'])}. First "
        f"target: lambda <= {res['lambda_max']:g}, all three pushes recovered and COT_sim at "
        f"most {res['ratio_allowed']:g}x the lowest walking one.\n\n"
        + md_table(
            [
                "set",
                "constrained lambda",
                "pushes recovered",
                "constrained COT_sim",
                "lowest walking COT_sim of the search",
                "ratio",
                "first target",
                "below every walking optimum",
            ],
            rows,
        )
    )


def headline(res):
    first = [r["set"] for r in res["sets"] if r.get("meets_first_target")]
    below = [r["set"] for r in res["sets"] if r.get("below_every_walking_optimum")]
    return (
        f"first robust-gait target met on sets {first or 'none'}; constrained COT_sim below every "
        f"walking optimum on sets {below or 'none'}"
    )
