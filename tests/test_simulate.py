"""Closed-loop simulation: event machinery, PFL, pushes."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxbiped import model as m
from jaxbiped import simulate as sim
from jaxbiped.control import PFL, S_MATRIX, Passive, Reference
from helpers import random_states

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
    for q, dq in zip(*random_states(rng, 5)):
        k, t = 23, float(ref.t[23])
        u = ctrl(t, k, q, dq, PARAMS)
        ddq = m.forward_dynamics(q, dq, u, PARAMS)
        q_des, dq_des = ref.state(t, k)
        ddq_ref = m.forward_dynamics(q_des, dq_des, ref.u[k], PARAMS)
        v = -70.0**2 * S @ (q - q_des) - 2 * 70.0 * S @ (dq - dq_des)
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
    for point, link_point in (("hip", None), ("torso", None)):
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


GAIT_FILE = str(__import__("pathlib").Path(__file__).parent / "data" / "set5_gait.npz")


@pytest.mark.slow
def test_simulate_cli_json(capsys):
    import json

    from jaxbiped import cli

    assert cli.main(["simulate", "--gait", GAIT_FILE, "--steps", "2", "--wn", "80", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["steps"]) == 2
    first = out["steps"][0]
    assert first["touchdown"] and not first["fell"]
    assert abs(first["step_length_m"] - 0.6) < 0.01
    assert first["cot"] > 0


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
