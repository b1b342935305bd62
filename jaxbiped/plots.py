"""Figures (matplotlib only; takes results, never traces).

Each function takes concrete arrays or result objects, draws one figure and,
if `path` is given, writes it (PNG, or GIF for animations) and closes it.
"""

from __future__ import annotations

import numpy as np

from . import model

JOINT_LABELS = ("stance hip q1", "swing hip q2", "stance knee q3", "swing knee q4", "torso q5")
TORQUE_LABELS = ("stance hip u1", "swing hip u2", "stance knee u3", "swing knee u4")


def pyplot():
    """`matplotlib.pyplot` with the non-interactive Agg backend (files only),
    except inside a Jupyter kernel, whose own backend is left alone so that
    the figures show in the notebook."""
    import sys

    import matplotlib

    if "ipykernel" not in sys.modules:
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def finish_figure(fig, path):
    """Save `fig` to `path` and close it, when `path` is given; returns `fig`."""
    if path is not None:
        fig.savefig(path, dpi=110, bbox_inches="tight")
        pyplot().close(fig)
    return fig


def _skeleton(q, params):
    pts = np.asarray(model.joint_positions(q, params))
    # stance foot - knee - hip - swing knee - swing foot, and hip - head
    return pts[[0, 1, 2, 3, 4]], pts[[2, 5]]


def stick_figure(sol, path=None, every: int = 5):
    """Paper Fig. 2: snapshots of the step with the COM path and the swing-foot path."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 5))
    p = sol.params
    n = sol.q.shape[0]
    for k in range(0, n, every):
        legs, torso = _skeleton(sol.q[k], p)
        shade = 0.3 + 0.7 * k / (n - 1)
        ax.plot(legs[:, 0], legs[:, 1], "-", color=(0.1, 0.3, shade), lw=1.2)
        ax.plot(torso[:, 0], torso[:, 1], "-", color=(shade, 0.3, 0.1), lw=1.5)
    com = np.asarray([model.com_position(q, p) for q in sol.q])
    feet = np.asarray([model.swing_foot_position(q, p) for q in sol.q])
    ax.plot(com[:, 0], com[:, 1], "k--", lw=1.5, label="centre of mass")
    ax.plot(feet[:, 0], feet[:, 1], "g-", lw=1.5, label="swing foot")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"Optimized step, COT = {sol.cot:.4f}")
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0))
    return finish_figure(fig, path)


def _joint_series(t, values, labels, ylabel, path):
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for i in range(values.shape[1]):
        ax.plot(t, values[:, i], label=labels[i])
    ax.set_xlabel("t (s)")
    ax.set_ylabel(ylabel)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    return finish_figure(fig, path)


def joint_angles(sol, path=None):
    """Paper Fig. 3: joint angles against time."""
    return _joint_series(sol.t, sol.q, JOINT_LABELS, "angle (rad)", path)


def joint_velocities(sol, path=None):
    """Paper Fig. 4: joint velocities against time."""
    labels = [name.replace("q", "dq") for name in JOINT_LABELS]
    return _joint_series(sol.t, sol.dq, labels, "velocity (rad/s)", path)


def torques(sol, path=None):
    """Paper Fig. 5: torques (zero-order hold), hips and knees in two subplots."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    t = sol.t
    for i in range(4):
        ax = axes[0] if i in (0, 1) else axes[1]
        u = sol.u[:, i]
        if u.shape[0] == t.shape[0] - 1:
            ax.step(t, np.append(u, u[-1]), where="post", label=TORQUE_LABELS[i])
        else:
            ax.plot(t, u, label=TORQUE_LABELS[i])
    for ax in axes:
        ax.set_ylabel("torque (N m)")
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    axes[1].set_xlabel("t (s)")
    return finish_figure(fig, path)


def _gif_palette(rgb):
    """A 256-colour palette image for frames like `rgb` (a PIL RGB image).
    Its near-white entries are made pure white: Pillow maps colours onto a
    palette at reduced precision, and would paint the white background in
    whichever near-white entry it meets first."""
    from PIL import Image

    pal = rgb.quantize(colors=256, dither=Image.Dither.NONE)
    colours = np.asarray(pal.getpalette()[:768], dtype=np.int64).reshape(-1, 3)
    colours[colours.min(axis=1) >= 248] = 255
    pal.putpalette(colours.ravel().tolist())
    return pal


def walk_animation(frames, params, path, fps: int = 30, step_offsets=None):
    """Animated GIF of stick figures.

    `frames`: (K, 5) configurations; `step_offsets`: (K, 2) position of the stance
    foot of each frame in the world (zeros by default).
    """
    plt = pyplot()
    from PIL import Image

    frames = np.asarray(frames)
    if frames.ndim != 2 or frames.shape[0] == 0 or frames.shape[1] != 5:
        raise ValueError(f"frames must have shape (K, 5) with K >= 1, got {frames.shape}")
    offsets = np.zeros((len(frames), 2)) if step_offsets is None else np.asarray(step_offsets)
    if offsets.shape != (len(frames), 2):
        raise ValueError(f"step_offsets must have shape ({len(frames)}, 2), got {offsets.shape}")
    all_pts = (
        np.stack([np.asarray(model.joint_positions(q, params)) for q in frames]) + offsets[:, None]
    )
    fig, ax = plt.subplots(figsize=(8, 3.5))
    ax.set_xlim(all_pts[..., 0].min() - 0.3, all_pts[..., 0].max() + 0.3)
    ax.set_ylim(-0.05, all_pts[..., 1].max() + 0.1)
    ax.set_aspect("equal")
    ax.axhline(0.0, color="0.5", lw=0.8)
    (legs,) = ax.plot([], [], "-o", color="tab:blue", lw=2, ms=3, animated=True)
    (torso,) = ax.plot([], [], "-", color="tab:red", lw=3, animated=True)
    # The axes, ticks and ground are drawn once; each frame restores them and
    # draws the two moving lines only (redrawing the whole figure per frame,
    # as matplotlib's animation writers do, took most of the main job's time).
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    images, palette = [], None
    for pts in all_pts:
        canvas.restore_region(background)
        legs.set_data(pts[[0, 1, 2, 3, 4], 0], pts[[0, 1, 2, 3, 4], 1])
        torso.set_data(pts[[2, 5], 0], pts[[2, 5], 1])
        ax.draw_artist(legs)
        ax.draw_artist(torso)
        rgb = Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3].copy())
        # every frame has the first frame's colours: map onto its palette
        # instead of building one per frame
        if palette is None:
            palette = _gif_palette(rgb)
        images.append(rgb.quantize(palette=palette, dither=Image.Dither.NONE))
    plt.close(fig)
    images[0].save(
        path, save_all=True, append_images=images[1:], duration=int(round(1000 / fps)), loop=0
    )
    return path


def gait_animation(sol, path, steps: int = 4):
    """GIF of `steps` repetitions of the optimized step (legs alternate)."""
    frames, offsets = [], []
    for s in range(steps):
        for k in range(sol.q.shape[0] - 1):
            frames.append(sol.q[k])
            offsets.append([s * float(sol.spec.stride), 0.0])
    return walk_animation(
        np.asarray(frames),
        sol.params,
        path,
        fps=int(round(1 / (sol.t[1] - sol.t[0]) / 2)),
        step_offsets=np.asarray(offsets),
    )


def _walk_series(res):
    """Concatenate the per-step samples of a `walk` result into one time series."""
    ts, xs, es, offsets = [], [], [], []
    t0, x0 = 0.0, 0.0
    for i in range(np.asarray(res.duration).shape[0]):
        t = np.asarray(res.ts[i])
        ok = np.isfinite(t)
        ts.append(t0 + t[ok])
        xs.append(np.asarray(res.xs[i])[ok])
        es.append(np.asarray(res.energy[i])[ok])
        offsets.append(np.tile([x0, 0.0], (int(ok.sum()), 1)))
        if bool(np.asarray(res.fell[i])):
            break
        t0 += float(res.duration[i])
        x0 += float(res.step_length[i])
    return np.concatenate(ts), np.concatenate(xs), np.concatenate(es), np.concatenate(offsets)


def walk_angles(res, reference, path=None):
    """Simulated joint angles against the reference (which restarts at every impact)."""
    plt = pyplot()
    t, x, _, _ = _walk_series(res)
    fig, axes = plt.subplots(5, 1, figsize=(8, 9), sharex=True)
    durations = np.asarray(res.duration)
    fell = np.asarray(res.fell)
    n_steps = int(np.argmax(fell)) + 1 if fell.any() else len(durations)
    starts = np.concatenate([[0.0], np.cumsum(durations[: n_steps - 1])])
    for i, ax in enumerate(axes):
        ax.plot(t, x[:, i], label="simulated")
        for s, t0 in enumerate(starts):  # the reference clock restarts at every impact
            ax.plot(
                t0 + np.asarray(reference.t),
                np.asarray(reference.q[:, i]),
                "k:",
                lw=1,
                label="reference" if s == 0 else None,
            )
        ax.set_ylabel(JOINT_LABELS[i].split()[-1])
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    axes[-1].set_xlabel("t (s)")
    return finish_figure(fig, path) and path


def walk_energy(res, path=None):
    """Actuator energy used (cumulative work sum |u dq|, J) and mechanical energy over time."""
    plt = pyplot()
    t, _, e, _ = _walk_series(res)
    used, w0 = [], 0.0  # work restarts at 0 every step: add up the previous steps'
    for i in range(np.asarray(res.duration).shape[0]):
        w = np.asarray(res.work_samples[i])
        used.append(w0 + w[np.isfinite(np.asarray(res.ts[i]))])
        if bool(np.asarray(res.fell[i])):
            break
        w0 += float(res.work[i])
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    ax1.plot(t, np.concatenate(used))
    ax1.set_ylabel("energy used (J)")
    ax2.plot(t, e)
    ax2.set_ylabel("kinetic + potential (J)")
    ax2.set_xlabel("t (s)")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
    return finish_figure(fig, path) and path


def walk_stick_figure(res, params, path=None, every: int = 6):
    """Stick-figure snapshots of a simulated walk in the world frame, with the hip path."""
    plt = pyplot()
    t, x, _, off = _walk_series(res)
    pts = np.stack([np.asarray(model.joint_positions(q, params)) for q in x[:, :5]]) + off[:, None]
    fig, ax = plt.subplots(figsize=(10, 3.5))
    for k in range(0, len(t), every):
        shade = 0.2 + 0.7 * k / max(1, len(t) - 1)
        ax.plot(
            pts[k, [0, 1, 2, 3, 4], 0],
            pts[k, [0, 1, 2, 3, 4], 1],
            "-",
            color=(0.1, 0.3, shade),
            lw=1,
        )
        ax.plot(pts[k, [2, 5], 0], pts[k, [2, 5], 1], "-", color=(shade, 0.3, 0.1), lw=1.3)
    ax.plot(pts[:, 2, 0], pts[:, 2, 1], "k--", lw=1, label="hip")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return finish_figure(fig, path) and path


def walk_gif(res, params, path, stride_every: int = 2):
    """Animated GIF of a simulated walk (world frame)."""
    _, x, _, off = _walk_series(res)
    return walk_animation(
        x[::stride_every, :5], params, path, fps=25, step_offsets=off[::stride_every]
    )


def optima_scatter(cots, lams, counts, hyperextended, chosen=None, path=None):
    """COT of each distinct optimum against its smallest lambda over the gains.

    `cots`, `lams`, `counts` (starts reaching it), `hyperextended` (bool): one
    entry per optimum; a lambda of nan (no fixed point at any gain) is drawn at
    the top edge. `chosen`: index of the optimum to ring.
    """
    plt = pyplot()
    cots, lams = np.asarray(cots, float), np.asarray(lams, float)
    counts, hyper = np.asarray(counts), np.asarray(hyperextended, bool)
    top = np.nanmax(lams) * 2 if np.isfinite(lams).any() else 10.0
    shown = np.where(np.isfinite(lams), lams, top)
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for mask, label, color in (
        (~hyper, "knees not hyperextended", "tab:blue"),
        (hyper, "a knee bent backwards", "tab:red"),
    ):
        if mask.any():
            ax.scatter(
                cots[mask], shown[mask], s=30 + 25 * counts[mask], c=color, alpha=0.8, label=label
            )
    nofp = ~np.isfinite(lams)
    if nofp.any():
        ax.scatter(cots[nofp], shown[nofp], marker="x", c="k", label="no fixed point")
    if chosen is not None:
        ax.scatter([cots[chosen]], [shown[chosen]], s=300, facecolors="none", edgecolors="k")
    ax.axhline(1.0, color="k", lw=0.8, ls="--")
    ax.set_yscale("log")
    ax.set_xscale("log")
    ax.set_xlabel("COT of the optimum")
    ax.set_ylabel("smallest lambda over the gains")
    ax.set_title("distinct optima (marker area: starts reaching it)")
    ax.legend(fontsize=8)
    return finish_figure(fig, path)
