"""One closed-loop step: jaxbiped (diffrax Dopri8) vs scipy solve_ivp (DOP853).

Both integrate the same PFL closed loop of the same gait, interval by interval
(zero-order-hold feed-forward), rtol = atol = 1e-9, with a terminal
touchdown event. scipy calls a jitted JAX right-hand side (the natural way to
use it with a JAX model; the per-call dispatch is part of its cost). Also the
Poincare Jacobian: jaxbiped's forward-mode autodiff through the whole step
against 20 central finite-difference simulations with scipy (21 with the
nominal run), and the accuracy of both against a reference Jacobian (the
saltation formula of `stability.saltation_jacobian` at rtol = atol = 1e-12,
an assembly independent of diffrax's event derivative). Last, the stability
sweep's core (the step and its Poincare Jacobian) for 9 gains wn = 60..100 as
one jitted vmapped call, against 9 calls of the single-gain jitted function.
Medians of repeated runs after compilation; compile time reported
separately. Writes JSON.

    python benchmarks/sim_vs_scipy.py [--set 5] [--wn 80] [--gait FILE.npz]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from scipy.integrate import solve_ivp

import jaxbiped  # noqa: F401
from jaxbiped import model
from jaxbiped import simulate as sim
from jaxbiped import stability
from jaxbiped.io import machine_info
from jaxbiped.control import PFL, Reference


def _median(fn, repeat=5):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _gait(args):
    from jaxbiped.io import load_gait

    if args.gait is not None:
        t, traj, _ = load_gait(args.gait)  # the file's own time grid
        return t, traj
    from jaxbiped.gait import GaitSpec, optimize

    sol = optimize(model.paper_params(args.set), GaitSpec())
    if not sol.converged:
        raise SystemExit(f"gait optimization failed: {sol.message()}")
    return sol.t, sol.trajectory


def scipy_step(rhs, x0, t_knots, arm_from):
    """Interval-by-interval DOP853 with a terminal touchdown event; returns x_minus, t."""
    x = np.asarray(x0, float)
    n = len(t_knots) - 1
    foot_y = jax.jit(lambda x: model.swing_foot_position(x[:5], params)[1])

    def event(t, x):
        return float(foot_y(x))

    event.terminal = True
    event.direction = -1
    for k in range(n + 1):
        t0 = t_knots[min(k, n)]
        t1 = t_knots[k + 1] if k < n else 2 * t_knots[-1]
        sol = solve_ivp(lambda t, x: np.asarray(rhs(t, x, k)), (t0, t1), x, method="DOP853",
                        rtol=1e-9, atol=1e-9, events=event if k >= arm_from else None)
        x = sol.y[:, -1]
        if sol.status == 1:
            return sol.y_events[0][0], sol.t_events[0][0]
    return x, t1


params = model.paper_params(5)


def main(argv=None):
    global params
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--set", type=int, default=5)
    ap.add_argument("--wn", type=float, default=80.0)
    ap.add_argument("--gait", type=Path, default=None)
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/sim_vs_scipy.json"))
    args = ap.parse_args(argv)
    params = model.paper_params(args.set)
    t, traj = _gait(args)
    ref = Reference(t=jnp.asarray(t), q=traj.q, dq=traj.dq, u=traj.u)
    ctrl = PFL(ref, wn=args.wn)
    x0 = jnp.concatenate([traj.q[0], traj.dq[0]])
    opts = sim.SimOptions()
    arm_from = int(round(opts.arm_fraction * ref.knots))

    # --- jaxbiped
    step = jax.jit(lambda x: sim.simulate_step(params, ctrl, x, ref.t, options=opts))
    t0 = time.perf_counter()
    r = jax.block_until_ready(step(x0))
    compile_step = time.perf_counter() - t0
    jax_step = _median(lambda: jax.block_until_ready(step(x0)))

    def step_and_jacobian(wn):  # what `jaxbiped stability` needs per gain
        c = PFL(ref, wn=wn)
        P = lambda x: sim.simulate_step(params, c, x, ref.t, options=opts).x_plus  # noqa: E731
        return P(x0), jax.jacfwd(P)(x0)

    jac_wn = jax.jit(step_and_jacobian)  # wn traced: one compilation for every gain
    wn = jnp.asarray(args.wn)
    t0 = time.perf_counter()
    J_ad = np.asarray(jax.block_until_ready(jac_wn(wn))[1])
    compile_jac = time.perf_counter() - t0
    jax_jac = _median(lambda: jax.block_until_ready(jac_wn(wn)), repeat=3)

    # reference Jacobian: saltation assembly at 1e-12 (valid for touchdown before T)
    tight = sim.SimOptions(rtol=1e-12, atol=1e-12)
    if float(r.duration) < float(ref.t[-1]):
        ref_kind = "saltation formula, rtol = atol = 1e-12"
        J_ref = np.asarray(jax.jit(lambda x: stability.saltation_jacobian(params, ctrl, x, ref.t, tight))(x0))
    else:
        ref_kind = "autodiff, rtol = atol = 1e-12 (touchdown after T: no saltation formula)"
        J_ref = np.asarray(jax.jit(jax.jacfwd(
            lambda x: sim.simulate_step(params, ctrl, x, ref.t, options=tight).x_plus))(x0))

    # --- scipy
    rhs_j = jax.jit(lambda t, x, k: sim._vector_field(t, jnp.concatenate([x, jnp.zeros(1)]),
                                                     (ctrl, params, k))[:10])
    rhs_j(0.0, np.asarray(x0), 0).block_until_ready()
    x_minus_sp, t_sp = scipy_step(rhs_j, np.asarray(x0), np.asarray(t), arm_from)
    scipy_step_s = _median(lambda: scipy_step(rhs_j, np.asarray(x0), np.asarray(t), arm_from), repeat=3)
    agree = float(np.max(np.abs(x_minus_sp - np.asarray(r.x_minus))))

    impact = jax.jit(lambda x: jnp.concatenate(model.impact_map(x[:5], x[5:], params)))

    def scipy_map(x):
        xm, _ = scipy_step(rhs_j, x, np.asarray(t), arm_from)
        return np.asarray(impact(xm))

    def fd_jacobian():
        eps = 1e-6
        base = np.asarray(x0)
        cols = []
        for i in range(10):
            e = np.zeros(10)
            e[i] = eps
            cols.append((scipy_map(base + e) - scipy_map(base - e)) / (2 * eps))
        scipy_map(base)  # the nominal run (21 simulations in all)
        return np.stack(cols, axis=1)

    t0 = time.perf_counter()
    J_fd = fd_jacobian()
    scipy_jac = time.perf_counter() - t0
    jac_diff = float(np.max(np.abs(J_fd - J_ad)) / max(1.0, np.max(np.abs(J_ad))))
    scale = max(1.0, float(np.max(np.abs(J_ref))))
    err_ad = float(np.max(np.abs(J_ad - J_ref)) / scale)
    err_fd = float(np.max(np.abs(J_fd - J_ref)) / scale)

    # --- 9 gains: one jitted vmapped call against 9 single-gain calls
    gains = jnp.linspace(60.0, 100.0, 9)
    sweep = jax.jit(jax.vmap(step_and_jacobian))
    t0 = time.perf_counter()
    xs_v, Js_v = jax.block_until_ready(sweep(gains))
    compile_sweep = time.perf_counter() - t0
    sweep_s = _median(lambda: jax.block_until_ready(sweep(gains)), repeat=3)
    seq_s = _median(lambda: [jax.block_until_ready(jac_wn(w)) for w in gains], repeat=3)
    one = [np.asarray(jac_wn(w)[1]) for w in gains]
    sweep_diff = float(max(np.max(np.abs(np.asarray(Js_v[i]) - one[i])) for i in range(9)))

    res = {
        "benchmark": "sim_vs_scipy", "date": time.strftime("%Y-%m-%d"),
        "machine": machine_info(),
        "set": args.set, "wn": args.wn,
        "step_seconds": {"jaxbiped": jax_step, "scipy_dop853": scipy_step_s},
        "step_speedup": scipy_step_s / jax_step,
        "touchdown_state_max_abs_difference": agree,
        "touchdown_time": {"jaxbiped": float(r.duration), "scipy": float(t_sp)},
        "poincare_jacobian_seconds": {"jaxbiped_autodiff": jax_jac, "scipy_21_fd_simulations": scipy_jac},
        "jacobian_speedup": scipy_jac / jax_jac,
        "jacobian_relative_difference_fd_vs_autodiff": jac_diff,
        "jacobian_reference": ref_kind,
        "jacobian_relative_error_vs_reference": {"jaxbiped_autodiff_1e-9": err_ad,
                                                 "scipy_fd_1e-9_eps_1e-6": err_fd},
        "sweep_9_gains": {"gains": np.asarray(gains).tolist(),
                          "vmapped_one_jitted_call_seconds": sweep_s,
                          "nine_single_gain_calls_seconds": seq_s,
                          "max_abs_difference_vmapped_vs_single": sweep_diff},
        "compile_seconds": {"step": compile_step, "jacobian": compile_jac, "sweep_9_gains": compile_sweep},
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(res, indent=2) + "\n")
    print(f"one closed-loop step (set {args.set}, wn {args.wn}): jaxbiped {jax_step * 1e3:.1f} ms, "
          f"scipy DOP853 {scipy_step_s * 1e3:.1f} ms -> {res['step_speedup']:.1f}x; "
          f"touchdown states agree to {agree:.1e}")
    print(f"Poincare Jacobian: autodiff {jax_jac * 1e3:.1f} ms, 21 scipy simulations {scipy_jac:.2f} s "
          f"-> {res['jacobian_speedup']:.1f}x; difference {jac_diff:.1e}")
    print(f"Jacobian error vs {ref_kind}: autodiff {err_ad:.1e}, scipy FD {err_fd:.1e}")
    print(f"9 gains (step + Poincare Jacobian): one vmapped jitted call {sweep_s:.2f} s, "
          f"9 single calls {seq_s:.2f} s; agree to {sweep_diff:.1e}")
    print(f"compile: step {compile_step:.1f} s, jacobian {compile_jac:.1f} s; wrote {args.out}")


if __name__ == "__main__":
    main()
