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
The gait is jaxbiped's own optimum of the mass set, solved first.
Medians of repeated runs after compilation; compile time reported
separately.

    python -m benchmarks sim_vs_scipy
"""

from __future__ import annotations

import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.integrate import solve_ivp

import jaxbiped  # noqa: F401
from jaxbiped import model, stability
from jaxbiped import simulate as sim
from jaxbiped.control import PFL, Reference

from .specs import scaled_spec
from .tables import fmt, md_table

NAME = "sim_vs_scipy"
COMPARES = (
    "One closed-loop step (PFL, wn = 80, rtol = atol = 1e-9, touchdown event) of set 5's "
    "optimal gait: jaxbiped (diffrax Dopri8, jitted) against scipy `solve_ivp` DOP853 on a "
    "jitted JAX right-hand side; the Poincare Jacobian by forward-mode autodiff against 21 "
    "scipy simulations (central differences), both checked against the saltation formula at "
    "1e-12; and several gains (9 in the full run) as one vmapped call against one call each."
)
FULL = {"mass_set": 5, "wn": 80.0, "knots": 60, "repeat": 5, "gains": 9}
QUICK = {"mass_set": 5, "wn": 80.0, "knots": 20, "repeat": 1, "gains": 2}


def _median(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def _gait(mass_set, knots):
    from jaxbiped.gait import optimize

    spec = scaled_spec(knots)
    sol = optimize(model.paper_params(mass_set), spec)
    if not sol.converged:
        raise RuntimeError(f"gait optimization failed: {sol.message()}")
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
        sol = solve_ivp(
            lambda t, x, k=k: np.asarray(rhs(t, x, k)),
            (t0, t1),
            x,
            method="DOP853",
            rtol=1e-9,
            atol=1e-9,
            events=event if k >= arm_from else None,
        )
        x = sol.y[:, -1]
        if sol.status == 1:
            return sol.y_events[0][0], sol.t_events[0][0]
    return x, t1


params = model.paper_params(5)


def run(mass_set, wn, knots, repeat, gains):
    global params
    params = model.paper_params(mass_set)
    t, traj = _gait(mass_set, knots)
    ref = Reference(t=jnp.asarray(t), q=traj.q, dq=traj.dq, u=traj.u)
    ctrl = PFL(ref, wn=wn)
    x0 = jnp.concatenate([traj.q[0], traj.dq[0]])
    opts = sim.SimOptions()
    arm_from = int(round(opts.arm_fraction * ref.knots))

    # --- jaxbiped
    step = jax.jit(lambda x: sim.simulate_step(params, ctrl, x, ref.t, options=opts))
    t0 = time.perf_counter()
    r = jax.block_until_ready(step(x0))
    compile_step = time.perf_counter() - t0
    jax_step = _median(lambda: jax.block_until_ready(step(x0)), repeat)

    def step_and_jacobian(wn):  # what `jaxbiped stability` needs per gain
        c = PFL(ref, wn=wn)
        P = lambda x: sim.simulate_step(params, c, x, ref.t, options=opts).x_plus  # noqa: E731
        return P(x0), jax.jacfwd(P)(x0)

    jac_wn = jax.jit(step_and_jacobian)  # wn traced: one compilation for every gain
    wn_ = jnp.asarray(wn)
    t0 = time.perf_counter()
    J_ad = np.asarray(jax.block_until_ready(jac_wn(wn_))[1])
    compile_jac = time.perf_counter() - t0
    jax_jac = _median(lambda: jax.block_until_ready(jac_wn(wn_)), min(repeat, 3))

    # reference Jacobian: saltation assembly at 1e-12 (valid for touchdown before T)
    tight = sim.SimOptions(rtol=1e-12, atol=1e-12)
    if float(r.duration) < float(ref.t[-1]):
        ref_kind = "saltation formula, rtol = atol = 1e-12"
        J_ref = np.asarray(
            jax.jit(lambda x: stability.saltation_jacobian(params, ctrl, x, ref.t, tight))(x0)
        )
    else:
        ref_kind = "autodiff, rtol = atol = 1e-12 (touchdown after T: no saltation formula)"
        J_ref = np.asarray(
            jax.jit(
                jax.jacfwd(
                    lambda x: sim.simulate_step(params, ctrl, x, ref.t, options=tight).x_plus
                )
            )(x0)
        )

    # --- scipy
    rhs_j = jax.jit(
        lambda t, x, k: sim.vector_field(t, jnp.concatenate([x, jnp.zeros(1)]), (ctrl, params, k))[
            :10
        ]
    )
    rhs_j(0.0, np.asarray(x0), 0).block_until_ready()
    x_minus_sp, t_sp = scipy_step(rhs_j, np.asarray(x0), np.asarray(t), arm_from)
    scipy_step_s = _median(
        lambda: scipy_step(rhs_j, np.asarray(x0), np.asarray(t), arm_from), min(repeat, 3)
    )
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

    # --- the gains: one jitted vmapped call against one single-gain call each
    n_gains = gains
    gains = jnp.linspace(60.0, 100.0, n_gains)
    sweep = jax.jit(jax.vmap(step_and_jacobian))
    t0 = time.perf_counter()
    xs_v, Js_v = jax.block_until_ready(sweep(gains))
    compile_sweep = time.perf_counter() - t0
    sweep_s = _median(lambda: jax.block_until_ready(sweep(gains)), min(repeat, 3))
    # also the warm-up of the single calls: a gain taken from `gains` may retrace jac_wn
    one = [np.asarray(jac_wn(w)[1]) for w in gains]
    seq_s = _median(lambda: [jax.block_until_ready(jac_wn(w)) for w in gains], min(repeat, 3))
    sweep_diff = float(max(np.max(np.abs(np.asarray(Js_v[i]) - one[i])) for i in range(n_gains)))

    res = {
        "set": mass_set,
        "wn": wn,
        "knots": knots,
        "step_seconds": {"jaxbiped": jax_step, "scipy_dop853": scipy_step_s},
        "step_speedup": scipy_step_s / jax_step,
        "touchdown_state_max_abs_difference": agree,
        "touchdown_time": {"jaxbiped": float(r.duration), "scipy": float(t_sp)},
        "poincare_jacobian_seconds": {
            "jaxbiped_autodiff": jax_jac,
            "scipy_21_fd_simulations": scipy_jac,
        },
        "jacobian_speedup": scipy_jac / jax_jac,
        "jacobian_relative_difference_fd_vs_autodiff": jac_diff,
        "jacobian_reference": ref_kind,
        "jacobian_relative_error_vs_reference": {
            "jaxbiped_autodiff_1e-9": err_ad,
            "scipy_fd_1e-9_eps_1e-6": err_fd,
        },
        "sweep_gains": {
            "gains": np.asarray(gains).tolist(),
            "vmapped_one_jitted_call_seconds": sweep_s,
            "single_gain_calls_seconds": seq_s,
            "max_abs_difference_vmapped_vs_single": sweep_diff,
        },
        "compile_seconds": {
            "step": compile_step,
            "jacobian": compile_jac,
            "sweep_gains": compile_sweep,
        },
    }
    print(
        f"one step: jaxbiped {jax_step * 1e3:.1f} ms, scipy {scipy_step_s * 1e3:.1f} ms; "
        f"Jacobian: autodiff {jax_jac:.2f} s, scipy FD {scipy_jac:.2f} s"
    )
    return res


def table(r):
    st, jc, er, c = (
        r["step_seconds"],
        r["poincare_jacobian_seconds"],
        r["jacobian_relative_error_vs_reference"],
        r["compile_seconds"],
    )
    sw = r.get("sweep_gains") or r["sweep_9_gains"]  # older files: always 9 gains
    single = sw.get("single_gain_calls_seconds", sw.get("nine_single_gain_calls_seconds"))
    n = len(sw["gains"])
    rows = [
        (
            "one step",
            f"{fmt(1e3 * st['jaxbiped'])} ms",
            f"{fmt(1e3 * st['scipy_dop853'])} ms",
            fmt(r["step_speedup"]),
        ),
        (
            "Poincare Jacobian",
            f"{fmt(jc['jaxbiped_autodiff'])} s (forward-mode autodiff)",
            f"{fmt(jc['scipy_21_fd_simulations'])} s (21 simulations, central FD)",
            fmt(r["jacobian_speedup"]),
        ),
        (
            f"Jacobian error vs {r['jacobian_reference']} (relative)",
            fmt(er["jaxbiped_autodiff_1e-9"], 2),
            fmt(er["scipy_fd_1e-9_eps_1e-6"], 2),
            "-",
        ),
        (
            "touchdown state, largest difference",
            "",
            "",
            fmt(r["touchdown_state_max_abs_difference"], 2),
        ),
        (
            f"{n} gains, step + Jacobian",
            f"{fmt(sw['vmapped_one_jitted_call_seconds'])} s, one vmapped call",
            f"{fmt(single)} s as {n} jaxbiped single calls",
            fmt(single / sw["vmapped_one_jitted_call_seconds"]),
        ),
        (
            "compile",
            f"{fmt(c['step'])} s (step), {fmt(c['jacobian'])} s (Jacobian), "
            f"{fmt(c.get('sweep_gains', c.get('sweep_9_gains')))} s ({n} gains)",
            "-",
            "-",
        ),
    ]
    return f"Set {r['set']}, wn = {fmt(r['wn'])}.\n\n" + md_table(
        ["", "jaxbiped (diffrax Dopri8)", "scipy DOP853", "ratio"], rows
    )


def headline(r):
    return (
        f"one step {fmt(r['step_speedup'])}x faster than scipy DOP853, Poincare Jacobian "
        f"{fmt(r['jacobian_speedup'])}x faster than 21 scipy simulations"
    )
