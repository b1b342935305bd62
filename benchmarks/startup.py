"""What a process pays before and after its first gait solve, besides the
compile: the sparsity detection against reading the stored pattern, and the
main job's GIF against matplotlib's own animation writer.

- ``sparsity``: `optimize`'s block structure for the default spec in a fresh
  process, once with an empty cache directory (detection) and once with the
  directory that run filled (a file read).
- ``gif``: the main job's 240-frame GIF of set 5's default guess repeated 4
  times, by `plots.walk_animation` and by matplotlib's `FuncAnimation` with
  `PillowWriter` (the writer jaxbiped used before session 14), in one
  process, alternating.

Medians of `--repeat` runs. Writes `benchmarks/results/startup.json`.

    python benchmarks/startup.py [--repeat 2]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _structure_child(cache_dir: str) -> dict:
    import jaxbiped as jb

    om = sys.modules["jaxbiped.gait.optimize"]
    jb.enable_compilation_cache(cache_dir)
    t0 = time.perf_counter()
    S = om._structure(om._static_key(jb.GaitSpec()))
    return dict(seconds=time.perf_counter() - t0, structure=repr(S))


def _matplotlib_gif(frames, params, path, fps, offsets):
    """The writer jaxbiped used before session 14 (the baseline)."""
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.animation import FuncAnimation, PillowWriter

    from jaxbiped import model

    pts = np.stack([np.asarray(model.joint_positions(q, params)) for q in frames]) + offsets[:, None]
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.set_xlim(pts[..., 0].min() - 0.3, pts[..., 0].max() + 0.3)
    ax.set_ylim(-0.05, pts[..., 1].max() + 0.1)
    ax.set_aspect("equal")
    ax.axhline(0.0, color="0.5", lw=0.8)
    (legs,) = ax.plot([], [], "-o", color="tab:blue", lw=2, ms=3)
    (torso,) = ax.plot([], [], "-", color="tab:red", lw=3)

    def draw(i):
        legs.set_data(pts[i, [0, 1, 2, 3, 4], 0], pts[i, [0, 1, 2, 3, 4], 1])
        torso.set_data(pts[i, [2, 5], 0], pts[i, [2, 5], 1])
        return legs, torso

    FuncAnimation(fig, draw, frames=len(frames), blit=True).save(path, writer=PillowWriter(fps=fps))
    plt.close(fig)


def _gif(repeat: int) -> dict:
    import numpy as np

    import jaxbiped as jb
    from jaxbiped import plots

    p, spec = jb.paper_params(5), jb.GaitSpec()
    q = np.asarray(jb.default_guess(p, spec).q)[:-1]
    frames = np.concatenate([q] * 4)
    offsets = np.stack([np.repeat(np.arange(4) * float(spec.stride), len(q)),
                        np.zeros(len(frames))], axis=1)
    times = {"jaxbiped": [], "matplotlib": []}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(repeat):
            t0 = time.perf_counter()
            plots.walk_animation(frames, p, f"{tmp}/a.gif", fps=15, step_offsets=offsets)
            times["jaxbiped"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            _matplotlib_gif(frames, p, f"{tmp}/b.gif", 15, offsets)
            times["matplotlib"].append(time.perf_counter() - t0)
    return dict(frames=len(frames), seconds=times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--child-structure", help=argparse.SUPPRESS)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results" / "startup.json")
    args = ap.parse_args(argv)
    if args.child_structure:
        print(json.dumps(_structure_child(args.child_structure)))
        return
    from jaxbiped import io

    runs = {"detect": [], "read": []}
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as cache:
            for kind in ("detect", "read"):
                proc = subprocess.run([sys.executable, __file__, "--child-structure", cache],
                                      capture_output=True, text=True, cwd=ROOT)
                if proc.returncode:
                    raise SystemExit(f"structure child failed:\n{proc.stderr[-3000:]}")
                runs[kind].append(json.loads(proc.stdout.strip().splitlines()[-1]))
                print(f"sparsity {kind}: {runs[kind][-1]['seconds']:.2f} s", flush=True)
    if {r["structure"] for r in runs["detect"] + runs["read"]} != {runs["detect"][0]["structure"]}:
        raise SystemExit("the stored pattern gave another structure")
    gif = _gif(args.repeat)
    med = dict(sparsity_detect=statistics.median(r["seconds"] for r in runs["detect"]),
               sparsity_read=statistics.median(r["seconds"] for r in runs["read"]),
               gif_jaxbiped=statistics.median(gif["seconds"]["jaxbiped"]),
               gif_matplotlib=statistics.median(gif["seconds"]["matplotlib"]))
    report = dict(benchmark="startup", sparsity=runs, gif=gif, median_seconds=med,
                  machine=io.machine_info(), versions=io.package_versions(),
                  date=time.strftime("%Y-%m-%d"))
    io.atomic_write_json(args.out, report)
    for k, v in med.items():
        print(f"{k:16s} {v:7.2f} s")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
