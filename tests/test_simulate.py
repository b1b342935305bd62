"""Closed-loop simulation: event machinery, PFL, pushes."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import random_states

from jaxbiped import model as m
from jaxbiped import simulate as sim
from jaxbiped.control import PFL, S_MATRIX, Passive, Reference

PARAMS = m.paper_params(5)
TK = jnp.linspace(0.0, 0.6, 61)


def _fake_reference(rng, n=60, hold="still"):
    q = np.array([np.pi, np.pi, -0.2, -0.2, 0.0]) + 0.1 * rng.normal(size=(n + 1, 5))
    dq = rng.normal(size=(n + 1, 5))
    u = 20 * rng.normal(size=(n, 4))
    return Reference(t=jnp.linspace(0, 0.6, n + 1), q=q, dq=dq, u=u, hold=hold)


def test_passive_step_conserves_energy_through_event_machinery():
    x0 = jnp.array([3.3, 2.9, -0.2, -0.4, 0.1, 0.5, -1.0, 2.0, 0.3, -0.2])
    r = jax.jit(lambda x: sim.simulate_step(PARAMS, Passive(), x, TK))(x0)
    E = np.asarray(r.energy)
    E = E[np.isfinite(E)]
    assert E.size > 20, "the step ran through many intervals before it ended"
    E0 = float(m.total_energy(x0[:5], x0[5:], PARAMS))
    assert np.max(np.abs(E - E0)) / abs(E0) < 1e-8
    assert float(r.work) == 0.0


def test_pfl_applies_exactly_the_nominal_torque_on_the_reference(rng):
    ref = _fake_reference(rng)
    ctrl = PFL(ref, wn=80.0)
    for k in (0, 17, 59):
        t = float(ref.t[k] + 0.3 * (ref.t[k + 1] - ref.t[k]))
        q, dq = ref.state(t, k)
        np.testing.assert_allclose(ctrl(t, k, q, dq, PARAMS), ref.u[k], rtol=1e-10, atol=1e-9)


def test_pfl_linearises_the_outputs(rng):
    """Off the reference, S q'' equals S q''_ref + v (the PFL law), for random states."""
    ref = _fake_reference(rng)
    ctrl = PFL(ref, wn=70.0)
    S = S_MATRIX
    for q, dq in zip(*random_states(rng, 5), strict=True):
        k, t = 23, float(ref.t[23])
        u = ctrl(t, k, q, dq, PARAMS)
        ddq = m.forward_dynamics(q, dq, u, PARAMS)
        q_des, dq_des = ref.state(t, k)
        ddq_ref = m.forward_dynamics(q_des, dq_des, ref.u[k], PARAMS)
        v = -(70.0**2) * S @ (q - q_des) - 2 * 70.0 * S @ (dq - dq_des)
        np.testing.assert_allclose(S @ ddq, S @ ddq_ref + v, rtol=1e-9, atol=1e-7)


def test_still_hold_past_nominal_duration(rng):
    ref = _fake_reference(rng, hold="still")
    q, dq = ref.state(0.7, 60)
    np.testing.assert_allclose(q, ref.q[-1])
    np.testing.assert_allclose(ref.torque(60), 0.0)
    held = _fake_reference(rng, hold="torque")
    np.testing.assert_allclose(held.torque(60), held.u[-1])


def test_push_changes_momentum_by_the_impulse(rng):
    q, dq = (x[0] for x in random_states(rng, 1))
    for point in ("hip", "torso"):
        push = sim.make_push(point, magnitude=10.0, direction=(1.0, 0.0))
        dv = sim.push_velocity_change(q, push, PARAMS)
        # with the stance foot pinned, angular momentum about it changes by r x F dt
        H0 = m.angular_momentum(q, dq, PARAMS)
        H1 = m.angular_momentum(q, dq + dv, PARAMS)
        if point == "hip":
            r = m.joint_positions(q, PARAMS)[2]
        else:
            r = m.point_position(q, PARAMS, 4, PARAMS.com[4])
        np.testing.assert_allclose(H1 - H0, r[0] * 0.0 - r[1] * 10.0, rtol=1e-10)


def test_push_at_a_time_between_knots():
    """A push at t_p inside an interval (the interval is split there) equals the
    same push on a grid that has a knot at t_p (pushed at that interval's start).
    A passive robot ignores the grid, so both walks must agree to tolerance;
    pushing 5 ms earlier, or not at all, must not."""
    x0 = jnp.array([3.3, 2.9, -0.2, -0.4, 0.1, 0.5, -1.0, 2.0, 0.3, -0.2])
    shifted = TK.at[10].set(0.105)  # same shape: one compilation for all calls
    run = jax.jit(
        lambda tk, tp: sim.simulate_step(
            PARAMS, Passive(), x0, tk, push=sim.make_push("torso", 10.0, (1.0, 0.5), time=tp)
        )
    )
    a, b = run(TK, 0.105), run(shifted, 0.105)
    early, none = run(TK, 0.1), run(TK, -1.0)
    assert bool(a.fell) and float(a.duration) > 0.2, "the step runs well past the push"
    np.testing.assert_allclose(a.duration, b.duration, atol=1e-9)
    np.testing.assert_allclose(a.x_minus, b.x_minus, atol=1e-7)
    # one kick, at t_p: the energy is constant before it, jumps once, and is
    # constant after it (to the drift of a 1e-9 integrator over the fast fall)
    E = np.asarray(a.energy)
    E0 = float(m.total_energy(x0[:5], x0[5:], PARAMS))
    np.testing.assert_allclose(E[:10], E0, rtol=1e-9)  # samples up to t = 0.10
    assert abs(E[10] - E0) > 1.0
    assert np.ptp(E[10:][np.isfinite(E[10:])]) < 1e-7 * abs(E0)
    for other in (early, none):
        assert np.max(np.abs(np.asarray(other.x_minus - a.x_minus))) > 1e-3


def test_bad_inputs():
    with pytest.raises(ValueError, match="wn"):
        PFL(_fake_reference(np.random.default_rng(0)), wn=-1.0)
    with pytest.raises(ValueError, match="point"):
        sim.make_push("elbow")
    with pytest.raises(ValueError, match="hold"):
        Reference(t=TK, q=np.zeros((61, 5)), dq=np.zeros((61, 5)), u=np.zeros((60, 4)), hold="x")
    with pytest.raises(ValueError, match="u"):
        Reference(t=TK, q=np.zeros((61, 5)), dq=np.zeros((61, 5)), u=np.zeros((61, 4)))


def test_care_matches_scipy(rng):
    import scipy.linalg as sl

    from jaxbiped.control import care

    A, B = rng.normal(size=(10, 10)), rng.normal(size=(10, 4))
    Q, R = np.diag(rng.uniform(0.5, 2, 10)), 0.1 * np.eye(4)
    P = np.asarray(care(jnp.asarray(A), jnp.asarray(B), jnp.asarray(Q), jnp.asarray(R)))
    P_ref = sl.solve_continuous_are(A, B, Q, R)
    np.testing.assert_allclose(P, P_ref, rtol=1e-9, atol=1e-9 * np.abs(P_ref).max())
    # the closed loop is stable
    K = np.linalg.solve(R, B.T @ P)
    assert np.linalg.eigvals(A - B @ K).real.max() < 0


GAIT_FILE = str(Path(__file__).parent / "data" / "set5_gait.npz")


@pytest.mark.slow
def test_simulate_cli_json(capsys, tmp_path):
    import json

    from jaxbiped import cli

    assert (
        cli.main(
            [
                "simulate",
                "--gait",
                GAIT_FILE,
                "--steps",
                "2",
                "--wn",
                "80",
                "--json",
                "--push",
                "torso",
                "--push-impulse",
                "2",
                "--push-time",
                "0.105",
                "--out",
                str(tmp_path),
            ]
        )
        == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert len(out["steps"]) == 2
    assert out["push"]["time_s"] == 0.105 and out["push"]["impulse_Ns"] == [2.0, 0.0]
    assert out["cot_optimized"] == pytest.approx(0.0534136498691179)  # the file's own COT
    first = out["steps"][0]
    assert first["touchdown"] and not first["fell"]
    assert 0.5 < first["step_length_m"] < 0.7  # a forward step (the push changes its length)
    assert first["cot"] > 0
    for name in ("angles", "energy", "stick_figure", "animation"):
        assert Path(out["files"][name]).stat().st_size > 1000


def test_simulate_cli_bad_input(tmp_path, capsys):
    from jaxbiped import cli

    assert cli.main(["simulate", "--gait", GAIT_FILE, "--wn", "0"]) == 2
    assert "--wn" in capsys.readouterr().err
    assert cli.main(["simulate", "--gait", str(tmp_path / "none.npz")]) == 2
    assert "not found" in capsys.readouterr().err
    bad = tmp_path / "bad.npz"
    np.savez(bad, q=np.zeros((5, 4)), dq=np.zeros((5, 5)), u=np.zeros((4, 4)))
    assert cli.main(["simulate", "--gait", str(bad)]) == 2
    assert "shape" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["simulate", "--gait", GAIT_FILE, "--push", "elbow"])


def _self_generated_reference(sub=20, window=0.25):
    """A trajectory of the model itself: the set-5 gait's zero-order-hold torques,
    integrated open loop from its initial state by scipy's DOP853 at 1e-12 (an
    integrator independent of diffrax), sampled on a grid `sub` times finer than
    the gait's, over the first `window` s of the step: open loop the walk is
    unstable (0.2 rad off the gait by 0.2 s), but the swing foot stays in the
    air until about 0.28 s.
    Returns t (n+1,), x (n+1, 10), u (n, 4)."""
    from scipy.integrate import solve_ivp

    from jaxbiped.io import load_trajectory

    gait = load_trajectory(GAIT_FILE)
    h = 0.6 / 60 / sub
    n = int(round(window / h))
    t = h * np.arange(n + 1)
    u = np.repeat(np.asarray(gait.u), sub, axis=0)[:n]  # u_k held on its sub-intervals
    rhs = jax.jit(
        lambda x, uk: jnp.concatenate([x[5:], m.forward_dynamics(x[:5], x[5:], uk, PARAMS)])
    )
    x = np.concatenate([gait.q[0], gait.dq[0]])
    xs = [x]
    for k in range(n):  # interval by interval: the torque jumps only at the knots
        sol = solve_ivp(
            lambda _, y: np.asarray(rhs(y, u[k])),
            (t[k], t[k + 1]),
            x,
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
        )
        x = sol.y[:, -1]
        xs.append(x)
    return t, np.array(xs), u


def test_pfl_tracks_a_trajectory_of_the_model_at_solver_tolerance():
    """PFL on a reference that is an exact trajectory of the model, started on it.

    Under exact tracking v = 0 and PFL returns U_ff (eq. 11 as read in the
    docs), so the closed loop reproduces the open-loop trajectory; what is left
    is integrator error plus the effect of interpolating the reference between
    knots. The error is measured at the knots, where the reference is the
    simulated state itself (the interpolant's own error between knots is not a
    tracking error). The interpolant's error between knots (O(h^4) in q, O(h^3)
    in dq; the feed-forward jumps only at knots) drives the feedback and sets
    the floor: measured on this gait at wn = 80 it falls 16x per halving of h
    (1.2e-6, 7.7e-8, 4.8e-9 for h = 2, 1, 0.5 ms) and does not change when the
    tolerance goes from 1e-9 to 1e-12; linear interpolation gives 1e-3. With
    h = 0.5 ms it is at the solver's 1e-9 level, hence the bound 1e-8.
    A feed-forward off by 1 N m is not a trajectory of the model: the same
    measure must then show the feedback fighting it, at least Delta q'' / wn^2
    ~ (1 N m / 1 kg m^2) / 80^2 ~ 1e-4 (the failing case).
    """
    t, xs, u = _self_generated_reference()
    n = len(t) - 1
    assert np.all(m.swing_foot_position(jnp.asarray(xs[-1, :5]), PARAMS)[1] > 0.0)

    @jax.jit
    def track(ctrl):
        r = sim.simulate_step(PARAMS, ctrl, jnp.asarray(xs[0]), jnp.asarray(t))
        return r.xs[:n], r.ts[:n]

    def error(u_ff):
        ref = Reference(t=t, q=xs[:, :5], dq=xs[:, 5:], u=u_ff, interpolation="cubic")
        x_cl, ts = track(PFL(ref, wn=80.0))
        np.testing.assert_allclose(ts, t[1:], atol=1e-12)  # samples at the knots, all before T
        return np.max(np.abs(np.asarray(x_cl) - xs[1:]))

    exact = error(u)
    off = u.copy()
    off[:, 1] += 1.0
    perturbed = error(off)
    print(f"tracking error: exact reference {exact:.1e}, feed-forward off by 1 N m {perturbed:.1e}")
    assert exact < 1e-8
    assert perturbed > 1e-4


def test_walk_animation_frames_and_bad_input(tmp_path):
    from PIL import Image

    from jaxbiped import plots

    p = m.paper_params(5)
    q = np.array([0.2, -0.3, 0.1, 0.2, 0.05])
    frames = np.stack([q, q + 0.1, q - 0.1])
    path = plots.walk_animation(frames, p, str(tmp_path / "a.gif"), fps=10)
    with Image.open(path) as im:
        assert im.n_frames == 3 and im.info["duration"] == 100
        firsts = []
        for k in range(3):
            im.seek(k)
            rgb = im.convert("RGB")
            assert rgb.getpixel((2, 2)) == (255, 255, 255)  # the background stays white
            firsts.append(np.asarray(rgb))
    assert not np.array_equal(firsts[0], firsts[1])  # the figure moves
    with pytest.raises(ValueError, match="frames"):
        plots.walk_animation(np.zeros((0, 5)), p, str(tmp_path / "b.gif"))
    with pytest.raises(ValueError, match="step_offsets"):
        plots.walk_animation(frames, p, str(tmp_path / "b.gif"), step_offsets=np.zeros((2, 2)))
