"""Fast checks of the CasADi/IPOPT baseline (support/casadi_biped): physics first.

No IPOPT solve and no C compilation here (they take minutes) except in the
one test marked slow; the benchmark ``python -m benchmarks casadi_baseline``
does the rest.
"""

from __future__ import annotations

import pickle
import shutil

import numpy as np
import pytest

ca = pytest.importorskip("casadi", reason="the CasADi baseline needs casadi (pip install casadi)")

from support.casadi_biped import gait as G  # noqa: E402
from support.casadi_biped import model as M  # noqa: E402

MASS_SETS = [M.PAPER_MASS_SETS[k] for k in (1, 3, 5)]


def _random_state(rng):
    q = np.array([np.pi, np.pi, 0.0, 0.0, 0.0]) + rng.uniform(-0.6, 0.6, 5)
    dq = rng.uniform(-2.0, 2.0, 5)
    return q, dq


@pytest.mark.parametrize("masses", MASS_SETS)
def test_mass_matrix_spd(masses):
    rng = np.random.default_rng(0)
    nm = M.NumpyModel(masses)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 5)
        D = nm.D(q)
        np.testing.assert_allclose(D, D.T, atol=1e-12)
        assert np.linalg.eigvalsh(D).min() > 1e-3


def test_model_matches_independent_lagrangian():
    """D and C q' + G against CasADi AD of T and V built from COM velocities."""
    m = M.PAPER_MASS_SETS[2]
    q = ca.SX.sym("q", 5)
    dq = ca.SX.sym("dq", 5)
    dth = M.abs_angles(dq)
    ke = pe = 0
    for i in range(5):
        p = M.point(q, M._COM_COEFFS[i])
        v = ca.jtimes(p, q, dq)
        ke += 0.5 * m[i] * ca.dot(v, v) + 0.5 * m[i] * M.LENGTHS[i] ** 2 / 12 * dth[i] ** 2
        pe += m[i] * M.G_ACC * p[1]
    lag = ke - pe
    D_ref = ca.hessian(ke, dq)[0]
    bias_ref = ca.jtimes(ca.gradient(lag, dq), q, dq) - ca.gradient(lag, q)
    ref = ca.Function("ref", [q, dq], [D_ref, bias_ref])
    rng = np.random.default_rng(1)
    for _ in range(5):
        qv, dqv = _random_state(rng)
        Dr, br = ref(qv, dqv)
        np.testing.assert_allclose(np.array(M.mass_matrix(qv, m)), np.array(Dr), atol=1e-10)
        np.testing.assert_allclose(np.array(M.bias(qv, dqv, m)), np.array(br), atol=1e-10)


def _rk4(nm, q, dq, u, h, n):
    def f(x):
        return np.concatenate([x[5:], nm.f(x[:5], x[5:], u)])

    x = np.concatenate([q, dq])
    for _ in range(n):
        k1 = f(x)
        k2 = f(x + h / 2 * k1)
        k3 = f(x + h / 2 * k2)
        k4 = f(x + h * k3)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x[:5], x[5:]


def test_energy_conserved_unforced():
    nm = M.NumpyModel(M.PAPER_MASS_SETS[1])
    q = np.array([np.pi + 0.2, np.pi - 0.3, -0.2, -0.4, 0.1])
    dq = np.array([0.5, -1.0, 0.3, 0.8, -0.2])
    e0 = sum(nm.energy(q, dq))
    q1, dq1 = _rk4(nm, q, dq, np.zeros(4), 1e-3, 300)
    e1 = sum(nm.energy(q1, dq1))
    assert np.linalg.norm(dq1 - dq) > 0.1  # it really moved
    assert abs(e1 - e0) < 1e-6 * max(1.0, abs(e0))


def test_normal_force_static():
    """Standing still: F_y = M g."""
    m = M.PAPER_MASS_SETS[4]
    nm = M.NumpyModel(m)
    q = np.array([np.pi, np.pi, 0.0, 0.0, 0.0])
    # gravity torques are zero in the straight vertical pose, so u = 0 holds it
    np.testing.assert_allclose(nm.f(q, np.zeros(5), np.zeros(4)), 0.0, atol=1e-12)
    assert nm.normal_force(q, np.zeros(5), np.zeros(4)) == pytest.approx(m.sum() * M.G_ACC)


@pytest.mark.parametrize("masses", MASS_SETS)
def test_impact_map(masses):
    nm = M.NumpyModel(masses)
    a = 0.37
    q = np.array([np.pi - a, np.pi + a, -0.05, -0.1, 0.05])
    dq = np.array([1.0, -2.0, 0.5, -1.0, 0.3])
    p_contact = nm.swing_foot(q)
    qp, dqp, impulse, v_old = nm.impact(q, dq)
    # relabelling: q+ = R q, and R R = identity
    np.testing.assert_allclose(qp, M.RELABEL @ q)
    np.testing.assert_allclose(M.RELABEL @ M.RELABEL, np.eye(5))
    # the touching foot is at rest after impact: in pre-relabel coordinates its
    # velocity is J_foot dq_old + v_stance_old = 0
    qs = ca.SX.sym("q", 5)
    J = np.array(ca.Function("J", [qs], [M.point_jacobian(qs, M._FOOT_COEFFS)])(q))
    np.testing.assert_allclose(J @ (M.RELABEL @ dqp) + v_old, 0.0, atol=1e-10)
    # angular momentum about the contact point is conserved (the impulse acts there)
    h_before = nm.angular_momentum(q, dq, p_contact)
    h_after = nm.angular_momentum(qp, dqp, np.zeros(2))  # new stance foot = origin
    assert h_after == pytest.approx(h_before, rel=1e-10, abs=1e-10)
    # an inelastic impact does not create kinetic energy
    assert nm.energy(qp, dqp)[0] <= nm.energy(q, dq)[0] + 1e-12


def test_defects_vanish_on_integrated_trajectory():
    """Trapezoid/ZOH defects of an exact (fine RK4) ZOH trajectory are O(h^3)."""
    m = M.PAPER_MASS_SETS[3]
    nm = M.NumpyModel(m)
    f_int = G.interval_function(G.N_DEFAULT)
    q = np.array([np.pi + 0.3, np.pi - 0.3, -0.1, -0.3, 0.05])
    dq = np.array([-1.0, 1.5, 0.2, -0.5, 0.1])
    u = np.array([5.0, -3.0, 2.0, 1.0])
    errs = []
    for h in (0.01, 0.005):
        T = h * G.N_DEFAULT  # interval_function uses h = T/N
        p = G.params(m, T=T)
        q1, dq1 = _rk4(nm, q, dq, u, h / 50, 50)
        d = np.array(f_int(q, dq, q1, dq1, u, p)[0]).ravel()
        errs.append(np.abs(d).max())
        # the same defect recomputed from the formula, with the numpy model
        fd = dq1 - dq - h / 2 * (nm.f(q, dq, u) + nm.f(q1, dq1, u))
        np.testing.assert_allclose(d[5:], fd, atol=1e-12)
    # local truncation error h^3/12 |x'''|: ~1e-3 at h = 0.01 for this fast state
    assert errs[0] < 2e-3
    assert 6.0 < errs[0] / errs[1] < 10.0  # third order: ratio 8 when h halves


def test_layout_and_guess():
    N = G.N_DEFAULT
    assert G.n_vars(N) == 850
    w = G.initial_guess(M.PAPER_MASS_SETS[1])
    assert w.shape == (850,)
    q, dq, u = G.unpack(w)
    assert q.shape == (N + 1, 5) and dq.shape == (N + 1, 5) and u.shape == (N, 4)
    np.testing.assert_array_equal(G.pack(q, dq, u), w)
    nm = M.NumpyModel(M.PAPER_MASS_SETS[1])
    np.testing.assert_allclose(nm.swing_foot(q[0]), [-G.D_DEFAULT, 0.0], atol=1e-12)
    np.testing.assert_allclose(nm.swing_foot(q[N]), [G.D_DEFAULT, 0.0], atol=1e-12)
    np.testing.assert_allclose(M.RELABEL @ q[N], q[0], atol=1e-12)
    assert nm.swing_foot(q[N // 2])[1] > 0.05
    viol = G.max_violation(w, M.PAPER_MASS_SETS[1])
    assert viol["foot_end"] < 1e-12 and viol["foot_start_redundant"] < 1e-12
    assert viol["periodic"] > 0  # the guess is not periodic in velocity


def test_naive_and_strong_builds_agree():
    """Same f and g from the plain MX build and the mapped closed-form build."""
    nlp_a = G.build_naive()
    nlp_b = G.build_strong()
    fa = ca.Function("a", [nlp_a["x"], nlp_a["p"]], [nlp_a["f"], nlp_a["g"]])
    fb = ca.Function("b", [nlp_b["x"], nlp_b["p"]], [nlp_b["f"], nlp_b["g"]])
    rng = np.random.default_rng(2)
    w = G.initial_guess() + 0.01 * rng.standard_normal(850)
    w[610:] = rng.uniform(-20, 20, 240)
    for p in (
        G.params(M.PAPER_MASS_SETS[1], eps2=0.01, w_cot=1.0),
        G.params(M.PAPER_MASS_SETS[5], w_cot=0.0, w_u2=1.0),
    ):
        a_f, a_g = fa(w, p)
        b_f, b_g = fb(w, p)
        assert float(a_f) == pytest.approx(float(b_f), rel=1e-12)
        np.testing.assert_allclose(np.array(a_g), np.array(b_g), rtol=1e-9, atol=1e-9)
    assert nlp_b["g"].shape[0] == 10 * 60 + 61 + 59 + 2 + 10 + 2


def test_epigraph_build_is_exact():
    """At s = sqrt(P^2 + eps2) the slack objective equals the regularised COT."""
    nlp = G.build_strong(epigraph=True)
    fn = ca.Function("e", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])
    w = G.initial_guess()
    w[610:] = np.random.default_rng(3).uniform(-20, 20, 240)
    m = M.PAPER_MASS_SETS[2]
    x = np.concatenate([w, G.epigraph_slacks(w, 0.01, margin=0.0)])
    f, g = fn(x, G.params(m, eps2=0.01, w_cot=1.0))
    assert float(f) == pytest.approx(G.cot_values(w, m, 0.01)[0], rel=1e-12)
    np.testing.assert_allclose(np.array(g).ravel()[-480:], 0.0, atol=1e-9)


@pytest.mark.parametrize("redundant,epigraph", [(False, False), (True, False), (False, True)])
def test_block_derivatives_match_casadi_ad(redundant, epigraph):
    """The compiled functions (per-block exact derivatives, assembled) against
    CasADi's own derivatives of the whole `build_strong` graph: same values,
    same sparsity, for the objective, constraints, Jacobian, Hessian, gradients."""
    N = 6
    mine = {f.name(): f for f in G.nlp_functions(N, redundant, epigraph)}
    ref = ca.nlpsol("ref", "ipopt", G.build_strong(N, redundant, epigraph))
    rng = np.random.default_rng(4)
    w = G.initial_guess(N=N) + 0.01 * rng.standard_normal(G.n_vars(N))
    w[10 * (N + 1) :] = rng.uniform(-20, 20, 4 * N)
    x = np.concatenate([w, G.epigraph_slacks(w, 0.1, N)]) if epigraph else w
    p = G.params(M.PAPER_MASS_SETS[3], eps2=0.1, w_cot=3.0, w_u2=0.7)
    lam_g = rng.standard_normal(mine["nlp_g"].size1_out(0))
    for name in ("nlp", "nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l", "nlp_grad"):
        r = ref.get_function(name) if name != "nlp" else ref.get_function("nlp_g")
        m = mine[name]
        if name == "nlp":
            np.testing.assert_allclose(np.array(m(x, p)[1]), np.array(r(x, p)), atol=1e-12)
            continue
        assert m.name_in() == r.name_in() and m.name_out() == r.name_out()
        args = (x, p) if r.n_in() == 2 else (x, p, 0.9, lam_g)
        a, b = r.call(list(args)), m.call(list(args))
        for i, (ra, mb) in enumerate(zip(a, b, strict=True)):
            assert r.sparsity_out(i) == m.sparsity_out(i), (name, i)
            scale = max(1.0, float(np.abs(np.array(ra.nonzeros())).max()))
            np.testing.assert_allclose(
                np.array(mb.nonzeros()), np.array(ra.nonzeros()), atol=1e-12 * scale, rtol=0
            )


def test_trajectory_checks_name_the_field():
    N = 4
    q, dq, u = np.zeros((N + 1, 5)), np.zeros((N + 1, 5)), np.zeros((N, 4))
    G.check_trajectory(q, dq, u, N)
    with pytest.raises(ValueError, match="dq must have shape"):
        G.check_trajectory(q, dq[:-1], u, N)
    with pytest.raises(ValueError, match="u must be finite"):
        G.check_trajectory(q, dq, np.full((N, 4), np.nan), N)
    with pytest.raises(ValueError, match="q must have shape"):
        G.check_trajectory(q[:, :4], dq, u, N)


@pytest.mark.slow
@pytest.mark.skipif(shutil.which("gcc") is None, reason="the strong build compiles C with gcc")
def test_solve_from_a_given_trajectory(tmp_path, monkeypatch):
    """`solve_from` starts IPOPT at the given arrays and converges from a start
    that is not the default guess; the solver survives pickling."""
    monkeypatch.setattr(G, "CACHE_DIR", tmp_path)
    N = 20
    solver = G.GaitSolver("strong", N=N)
    rng = np.random.default_rng(5)
    q, dq, u = G.unpack(G.initial_guess(N=N, lift=0.8), N)
    q = q + 0.02 * rng.standard_normal(q.shape)
    dq = dq + 0.1 * rng.standard_normal(dq.shape)
    u = rng.uniform(-5.0, 5.0, u.shape)
    m = M.PAPER_MASS_SETS[5]
    # no stage: the solution is the start itself, so the arrays are where they belong
    start = G.solve_from(solver, m, q, dq, u, stages=())
    for key, a in zip(("q", "dq", "u"), (q, dq, u), strict=True):
        np.testing.assert_array_equal(start.arrays(N)[key], a)
    solver = pickle.loads(pickle.dumps(solver))
    sol = G.solve_from(solver, m, q, dq, u, stages=G.DEFAULT_STAGES[:2])
    assert sol.success and all(s.success for s in sol.stages)
    assert sol.violation["max"] <= 1e-8
    assert sol.iters > 0 and np.abs(sol.w - start.w).max() > 0.1
