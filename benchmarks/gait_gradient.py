"""One gradient of lambda (the closed-loop Poincare spectral radius) with respect
to the whole gait: `codesign.lambda_and_gradient` (reverse mode) against
central finite differences of re-solved fixed points.

In one run, on the set-5 optimum of `tests/data/set5_gait.npz` (N = 60:
61 x 5 q, 61 x 5 dq, 60 x 4 u, 850 entries) with PFL at gain `wn`:

- `gradient`: `lambda_and_gradient` warm-started at the fixed point (Newton
  confirms it with one forward pass and its 10 tangents, then the two
  reverse passes): median of `repeat` after compilation, compile separate;
  its parts, the fixed point alone (`gait_lambda`, the same forward pass) and
  the gradient passes (the difference);
- `finite_differences`: central differences, two `gait_lambda` evaluations
  (warm-started at the fixed point) per entry, measured on `fd_entries`
  entries drawn at random and scaled to all 850 (the full baseline is
  2 x 850 evaluations); their agreement with the gradient's entries, and
  the agreement along one random direction of all entries and along wn;
- `forward_mode`: the forward-mode route, `jax.jvp` of `closed_loop_metrics`
  (the same first-order quantities) for `forward_chunk` one-hot tangents in one
  `vmap`, scaled to 850 tangents; its entries against the gradient's;
- `step_simulation`: one closed-loop step from the fixed point
  (`simulate_step`, jitted), the unit of the "step simulations" ratio.

    python -m benchmarks gait_gradient
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import jaxbiped  # noqa: F401  (float64)
from jaxbiped import model
from jaxbiped.codesign import closed_loop_metrics, gait_lambda, lambda_and_gradient
from jaxbiped.control import PFL, Reference
from jaxbiped.simulate import simulate_step

from .tables import fmt, md_table

NAME = "gait_gradient"
COMPARES = (
    "d lambda / d(gait), the gradient of the closed-loop spectral radius in every knot value "
    "q, dq, u of the set-5 gait (N = 60, 850 entries) and in wn: reverse mode "
    "(lambda_and_gradient) against forward mode (vmapped jvp of closed_loop_metrics) and "
    "central finite differences of re-solved fixed points (each measured on a subset of "
    "entries and scaled to all 850), all in units of one closed-loop step simulation."
)
FULL = {"wn": 100.0, "repeat": 5, "fd_entries": 40, "forward_chunk": 16, "h": 1e-4, "seed": 0}
QUICK = {"wn": 100.0, "repeat": 2, "fd_entries": 4, "forward_chunk": 2, "h": 1e-4, "seed": 0}

GAIT = Path(__file__).resolve().parent.parent / "tests" / "data" / "set5_gait.npz"
FIELDS = ("q", "dq", "u")
# central-difference steps per field (rad, rad/s, N m): the noise of a
# re-solved lambda is ~1e-9, so h ~ 1e-4 of each entry's scale balances it
# against the h^2 truncation error
U_SCALE = 10.0


def _timed(fn, repeat):
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = jax.block_until_ready(fn())
        times.append(time.perf_counter() - t0)
    return out, statistics.median(times), times


def run(wn, repeat, fd_entries, forward_chunk, h, seed):
    t_start = time.time()
    z = np.load(GAIT)
    gait = {k: np.asarray(z[k], float) for k in ("t", "q", "dq", "u")}
    n = gait["t"].shape[0] - 1
    gait["u"] = gait["u"][:n]
    p = model.paper_params(5)

    t0 = time.perf_counter()
    g0 = jax.block_until_ready(lambda_and_gradient(p, **gait, wn=wn))
    first_s = time.perf_counter() - t0
    xs = np.asarray(g0.fixed_point)
    tk = jnp.asarray(gait["t"])
    ctrl = PFL(Reference(t=tk, q=gait["q"], dq=gait["dq"], u=gait["u"]), wn)
    step = jax.jit(lambda x: simulate_step(p, ctrl, x, tk).x_plus)
    jax.block_until_ready(step(jnp.asarray(xs)))
    jax.block_until_ready(gait_lambda(p, **gait, wn=wn, x_guess=xs))
    # interleaved, so that the ratios compare times taken under the same load
    grad_times, value_times, step_times = [], [], []
    for _ in range(repeat):
        g, t, _ = _timed(lambda: lambda_and_gradient(p, **gait, wn=wn, x_guess=xs), 1)
        grad_times.append(t)
        value_times.append(_timed(lambda: gait_lambda(p, **gait, wn=wn, x_guess=xs), 1)[1])
        step_times += _timed(lambda: step(jnp.asarray(xs)), 3)[2]
    t_grad, t_value = statistics.median(grad_times), statistics.median(value_times)
    t_step = statistics.median(step_times)

    def lam(**change):
        out = gait_lambda(p, **(gait | {"wn": wn} | change), x_guess=xs)
        return float(out[0]), bool(out[2])

    grad = {"q": g.dlam_dq, "dq": g.dlam_ddq, "u": g.dlam_du}
    grad = {k: np.asarray(v) for k, v in grad.items()}
    sizes = {k: gait[k].size for k in FIELDS}
    total = sum(sizes.values())
    rng = np.random.default_rng(seed)
    picks = rng.choice(total, size=fd_entries, replace=False)
    bounds = np.cumsum([0] + [sizes[k] for k in FIELDS])
    rows, all_ok, evals = [], True, []
    for i in picks:
        f = int(np.searchsorted(bounds, i, side="right") - 1)
        name, j = FIELDS[f], int(i - bounds[f])
        step_h = h * (U_SCALE if name == "u" else 1.0)
        e = np.zeros(sizes[name])
        e[j] = step_h
        e = e.reshape(gait[name].shape)
        ta = time.perf_counter()
        (lp, okp), (lm, okm) = lam(**{name: gait[name] + e}), lam(**{name: gait[name] - e})
        evals.append((time.perf_counter() - ta) / 2)
        all_ok &= okp and okm
        rows.append(
            {
                "field": name,
                "index": np.unravel_index(j, gait[name].shape),
                "gradient": float(grad[name].ravel()[j]),
                "fd": (lp - lm) / (2 * step_h),
            }
        )
    for r in rows:
        r["index"] = [int(a) for a in r["index"]]
    t_eval = statistics.median(evals)
    g_sub = np.array([r["gradient"] for r in rows])
    fd_sub = np.array([r["fd"] for r in rows])
    scale = float(np.max(np.abs(np.concatenate([v.ravel() for v in grad.values()]))))

    d = {k: rng.standard_normal(gait[k].shape) * (U_SCALE if k == "u" else 1.0) for k in FIELDS}
    slope = float(sum(np.sum(grad[k] * d[k]) for k in FIELDS))
    lp, okp = lam(**{k: gait[k] + h * d[k] for k in FIELDS})
    lm, okm = lam(**{k: gait[k] - h * d[k] for k in FIELDS})
    fd_dir = (lp - lm) / (2 * h)
    hw = 1e-4 * wn
    (wp, okwp), (wm, okwm) = lam(wn=wn + hw), lam(wn=wn - hw)
    fd_wn = (wp - wm) / (2 * hw)
    all_ok &= okp and okm and okwp and okwm

    # forward mode: one-hot tangents of the first `forward_chunk` picked entries
    theta = tuple(jnp.asarray(gait[k]) for k in FIELDS)
    chunk = [(r["field"], r["index"]) for r in rows[:forward_chunk]]
    tangents = tuple(np.zeros((len(chunk),) + gait[k].shape) for k in FIELDS)
    for c, (name, idx) in enumerate(chunk):
        tangents[FIELDS.index(name)][(c, *idx)] = 1.0

    def lam_fwd(th):
        ref = Reference(t=tk, q=th[0], dq=th[1], u=th[2])
        return closed_loop_metrics(p, PFL(ref, wn), jnp.asarray(xs), tk).lam

    jvps = jax.jit(jax.vmap(lambda tan: jax.jvp(lam_fwd, (theta,), (tan,))[1]))
    t0 = time.perf_counter()
    jax.block_until_ready(jvps(tangents))
    fwd_first = time.perf_counter() - t0
    fwd, t_chunk, _ = _timed(lambda: jvps(tangents), repeat)
    fwd = np.asarray(fwd)
    rev = np.array([r["gradient"] for r in rows[:forward_chunk]])
    t_fwd_full = t_chunk * total / len(chunk)

    t_fd_full = 2 * total * t_eval
    return {
        "gait": str(GAIT.relative_to(GAIT.parent.parent.parent)),
        "mass_set": 5,
        "knots": n,
        "entries": total,
        "wn": wn,
        "repeat": repeat,
        "lam": float(g.lam),
        "cot_sim": float(g.cot_sim),
        "gap": float(g.gap),
        "eigenvalues_abs": np.abs(np.asarray(g.eigenvalues))[:3].tolist(),
        "converged": bool(g.converged),
        "gradient": {
            "first_call_s": first_s,
            "compile_s_approx": first_s - t_grad,
            "median_s": t_grad,
            "times_s": grad_times,
            "fixed_point_s": t_value,
            "passes_s": t_grad - t_value,
            "dlam_dwn": float(g.dlam_dwn),
        },
        "step_simulation": {"median_s": t_step},
        "forward_mode": {
            "tangents_per_call": len(chunk),
            "call_median_s": t_chunk,
            "first_call_s": fwd_first,
            "full_gradient_s_scaled": t_fwd_full,
            "entries": fwd.tolist(),
            "max_abs_diff_over_max_gradient": float(np.max(np.abs(fwd - rev)) / scale),
        },
        "finite_differences": {
            "h": {"q": h, "dq": h, "u": h * U_SCALE, "wn": hw},
            "evaluation_median_s": t_eval,
            "entries_measured": fd_entries,
            "full_gradient_s_scaled": t_fd_full,
            "all_converged": bool(all_ok),
            "entries": rows,
            "max_abs_error_over_max_gradient": float(np.max(np.abs(g_sub - fd_sub)) / scale),
            "direction": {
                "gradient": slope,
                "fd": fd_dir,
                "rel_error": abs(slope - fd_dir) / abs(fd_dir),
            },
            "wn": {
                "gradient": float(g.dlam_dwn),
                "fd": fd_wn,
                "rel_error": abs(float(g.dlam_dwn) - fd_wn) / abs(fd_wn),
            },
        },
        "ratios": {
            "gradient_in_step_sims": t_grad / t_step,
            "passes_in_step_sims": (t_grad - t_value) / t_step,
            "fd_full_in_step_sims": t_fd_full / t_step,
            "fd_over_gradient": t_fd_full / t_grad,
            "forward_full_in_step_sims": t_fwd_full / t_step,
            "forward_over_gradient": t_fwd_full / t_grad,
        },
        "wall_s": time.time() - t_start,
    }


def table(res):
    fm = res["forward_mode"]
    gr, fd, st, ra = (
        res["gradient"],
        res["finite_differences"],
        res["step_simulation"],
        res["ratios"],
    )
    body = [
        ("one closed-loop step simulation", fmt(st["median_s"]), "1", "-"),
        (
            "fixed point alone (Newton confirms x*, J)",
            fmt(gr["fixed_point_s"]),
            fmt(gr["fixed_point_s"] / st["median_s"]),
            "-",
        ),
        (
            "lambda_and_gradient (fixed point + 2 reverse passes)",
            fmt(gr["median_s"]),
            fmt(ra["gradient_in_step_sims"]),
            fmt(gr["compile_s_approx"]),
        ),
        (
            f"central FD, 2 x {res['entries']} evaluations (scaled from {fd['entries_measured']} entries)",
            fmt(fd["full_gradient_s_scaled"]),
            fmt(ra["fd_full_in_step_sims"]),
            "-",
        ),
        (
            f"forward mode, {res['entries']} tangents (scaled from "
            f"{fm['tangents_per_call']} in one vmap)",
            fmt(fm["full_gradient_s_scaled"]),
            fmt(ra["forward_full_in_step_sims"]),
            fmt(fm["first_call_s"] - fm["call_median_s"]),
        ),
    ]
    return (
        f"Set-5 gait `{res['gait']}` (N = {res['knots']}, {res['entries']} entries), PFL wn = "
        f"{fmt(res['wn'])} rad/s: lambda {fmt(res['lam'], 4)}, gap {fmt(res['gap'])}. Medians "
        f"of {res['repeat']}.\n\n"
        + md_table(["computation", "time (s)", "step simulations", "compile (s)"], body)
        + f"\n\nAgreement with central differences: along a random direction of all entries "
        f"{fmt(fd['direction']['rel_error'])} relative, along wn {fmt(fd['wn']['rel_error'])}; "
        f"on {fd['entries_measured']} single entries the largest error is "
        f"{fmt(fd['max_abs_error_over_max_gradient'])} of the largest gradient entry. "
        f"Forward mode on {fm['tangents_per_call']} entries: largest difference "
        f"{fmt(fm['max_abs_diff_over_max_gradient'])} of it."
    )


def headline(res):
    ra = res["ratios"]
    return (
        f"d lambda / d(gait), 850 entries: {fmt(ra['gradient_in_step_sims'])} step simulations "
        f"(forward mode {fmt(ra['forward_over_gradient'])}x, FD {fmt(ra['fd_over_gradient'])}x slower)"
    )
