"""Physics and API checks of the 5-link biped model."""

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from helpers import central_difference, random_states

from jaxbiped import model as m

PARAMS = m.paper_params(5)


def _e(th):
    return jnp.stack([-jnp.sin(th), jnp.cos(th)])


def _independent_coms(q, p):
    """Link COMs written straight from docs/formulation.md's chain, joint by joint."""
    L, c = p.lengths, p.com
    th1, th2 = q[4] + q[0], q[4] + q[1]
    th3, th4, th5 = q[4] + q[0] + q[2], q[4] + q[1] + q[3], q[4]
    knee_st = -L[2] * _e(th3)
    hip = knee_st - L[0] * _e(th1)
    knee_sw = hip + L[1] * _e(th2)
    return jnp.stack(
        [
            hip + c[0] * _e(th1),
            hip + c[1] * _e(th2),
            knee_st + c[2] * _e(th3),
            knee_sw + c[3] * _e(th4),
            hip + c[4] * _e(th5),
        ]
    ), jnp.array([th1, th2, th3, th4, th5])


def _independent_lagrangian(q, dq, p):
    (coms, _), (vcom, dth) = jax.jvp(lambda qq: _independent_coms(qq, p), (q,), (dq,))
    ke = 0.5 * jnp.sum(p.masses * jnp.sum(vcom**2, axis=1)) + 0.5 * jnp.sum(p.inertia * dth**2)
    pe = p.g * jnp.sum(p.masses * coms[:, 1])
    return ke, pe


def test_mass_matrix_spd_and_skew_property(rng):
    for q, dq in zip(*random_states(rng, 50), strict=True):
        D = np.asarray(m.mass_matrix(q, PARAMS))
        np.testing.assert_allclose(D, D.T, atol=1e-13)
        assert np.linalg.eigvalsh(D).min() > 0
        Ddot = jax.jvp(lambda qq: m.mass_matrix(qq, PARAMS), (q,), (dq,))[1]
        N = np.asarray(Ddot - 2 * m.coriolis_matrix(q, dq, PARAMS))
        np.testing.assert_allclose(N, -N.T, atol=1e-11)
        np.testing.assert_allclose(
            m.coriolis_matrix(q, dq, PARAMS) @ dq, m.coriolis_vector(q, dq, PARAMS), atol=1e-11
        )


def test_dynamics_match_independent_lagrangian(rng):
    for q, dq in zip(*random_states(rng, 20), strict=True):
        q, dq = jnp.asarray(q), jnp.asarray(dq)
        ke = lambda qq, vv: _independent_lagrangian(qq, vv, PARAMS)[0]
        pe = lambda qq: _independent_lagrangian(qq, dq, PARAMS)[1]
        D_ind = jax.hessian(ke, argnums=1)(q, dq)
        np.testing.assert_allclose(m.mass_matrix(q, PARAMS), D_ind, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(m.gravity_vector(q, PARAMS), jax.grad(pe)(q), atol=1e-10)
        # Lagrange: d/dt (dKE/ddq) - dKE/dq = C dq
        Ddq_dot = jax.jvp(lambda qq: jax.grad(ke, argnums=1)(qq, dq), (q,), (dq,))[1]
        h = Ddq_dot - jax.grad(ke, argnums=0)(q, dq)
        np.testing.assert_allclose(m.coriolis_vector(q, dq, PARAMS), h, atol=1e-10)
        np.testing.assert_allclose(m.kinetic_energy(q, dq, PARAMS), ke(q, dq), rtol=1e-13)


def test_forward_dynamics_solves_equation(rng):
    B = m.input_matrix()
    for q, dq in zip(*random_states(rng, 20), strict=True):
        u = rng.normal(size=4) * 30
        ddq = m.forward_dynamics(q, dq, u, PARAMS)
        res = (
            m.mass_matrix(q, PARAMS) @ ddq
            + m.coriolis_vector(q, dq, PARAMS)
            + m.gravity_vector(q, PARAMS)
            - B @ u
        )
        assert np.max(np.abs(res)) < 1e-10


def test_forward_dynamics_for_several_inputs_matches_one_at_a_time(rng):
    """The shared-factor form the transcription uses, values and derivatives."""
    for q, dq in zip(*random_states(rng, 5), strict=True):
        us = rng.normal(size=(3, 4)) * 30
        many = m.forward_dynamics_inputs(q, dq, us, PARAMS)
        one = jnp.stack([m.forward_dynamics(q, dq, u, PARAMS) for u in us])
        np.testing.assert_allclose(many, one, rtol=1e-13, atol=1e-12)
        # the custom JVP of the shared Cholesky solve, for a matrix right-hand side
        J_many = jax.jacfwd(lambda qq: m.forward_dynamics_inputs(qq, dq, us, PARAMS))(q)
        J_one = jax.jacfwd(
            lambda qq: jnp.stack([m.forward_dynamics(qq, dq, u, PARAMS) for u in us])
        )(q)
        np.testing.assert_allclose(J_many, J_one, rtol=1e-11, atol=1e-10)
        np.testing.assert_allclose(
            m.stance_force_from_accelerations(q, dq, many[1], PARAMS),
            m.stance_force(q, dq, us[1], PARAMS),
            rtol=1e-12,
            atol=1e-10,
        )


def test_stance_force_matches_com_acceleration(rng):
    """F = M (a_com - g_vec) with a_com from differentiating the independent COMs twice."""
    for q, dq in zip(*random_states(rng, 10), strict=True):
        u = rng.normal(size=4) * 30
        ddq = m.forward_dynamics(q, dq, u, PARAMS)
        M = float(PARAMS.total_mass)

        def com(qq):
            return PARAMS.masses @ _independent_coms(qq, PARAMS)[0] / M

        def vcom(qq, vv):
            return jax.jvp(com, (qq,), (vv,))[1]

        a = jax.jvp(lambda qq, vv: vcom(qq, vv), (q, dq), (dq, ddq))[1]
        expected = M * a + np.array([0.0, M * 9.81])
        np.testing.assert_allclose(
            m.stance_force(q, dq, u, PARAMS), expected, rtol=1e-10, atol=1e-9
        )


def test_point_jacobian_matches_autodiff(rng):
    q = random_states(rng, 1)[0][0]
    for link in range(5):
        s = 0.3 * float(PARAMS.lengths[link])
        J = m.point_jacobian(q, PARAMS, link, s)
        J_ad = jax.jacfwd(lambda qq: m.point_position(qq, PARAMS, link, s))(q)
        np.testing.assert_allclose(J, J_ad, atol=1e-13)
    np.testing.assert_allclose(
        m.point_position(q, PARAMS, "swing_tibia", PARAMS.lengths[3]),
        m.swing_foot_position(q, PARAMS),
        atol=1e-14,
    )


def test_standing_posture():
    q = jnp.array([np.pi, np.pi, 0.0, 0.0, 0.0])
    pts = np.asarray(m.joint_positions(q, PARAMS))
    np.testing.assert_allclose(pts[:, 0], 0.0, atol=1e-14)
    np.testing.assert_allclose(pts[:, 1], [0.0, 0.43, 0.83, 0.43, 0.0, 1.60], atol=1e-14)


def test_unforced_motion_conserves_energy():
    q0 = jnp.array([3.3, 2.9, -0.2, -0.4, 0.1])
    dq0 = jnp.array([0.5, -1.0, 2.0, 0.3, -0.2])
    term = diffrax.ODETerm(lambda t, x, p: m.state_derivative(x, jnp.zeros(4), p))
    ts = jnp.linspace(0.0, 1.0, 21)
    sol = diffrax.diffeqsolve(
        term,
        diffrax.Dopri8(),
        0.0,
        1.0,
        1e-3,
        jnp.concatenate([q0, dq0]),
        args=PARAMS,
        saveat=diffrax.SaveAt(ts=ts),
        max_steps=100_000,
        stepsize_controller=diffrax.PIDController(rtol=1e-13, atol=1e-13),
    )
    E = jax.vmap(lambda x: m.total_energy(x[:5], x[5:], PARAMS))(sol.ys)
    scale = float(m.kinetic_energy(q0, dq0, PARAMS) + abs(m.potential_energy(q0, PARAMS)))
    drift = float(jnp.max(jnp.abs(E - E[0]))) / scale
    assert drift < 1e-8, drift
    # The motion is not trivial: the state moved far from where it started.
    assert float(jnp.max(jnp.abs(sol.ys[-1] - sol.ys[0]))) > 0.5


def test_impact_physics(rng):
    qs, dqs = random_states(rng, 20)
    for q, dq in zip(qs, dqs, strict=True):
        res = m.impact(q, dq, PARAMS)
        # the touching foot is at rest after the impact (extended coordinates)
        v_touch = m.swing_foot_velocity(q, res.dq_plus_unlabelled, PARAMS) + res.liftoff_velocity
        np.testing.assert_allclose(v_touch, 0.0, atol=1e-11)
        # angular momentum about the contact point is conserved
        H_minus = m.angular_momentum(q, dq, PARAMS, point=m.swing_foot_position(q, PARAMS))
        H_plus = m.angular_momentum(res.q_plus, res.dq_plus, PARAMS)
        np.testing.assert_allclose(H_plus, H_minus, rtol=1e-11, atol=1e-11)
        # in the relabelled model the new swing foot moves as the old stance foot lifts off
        np.testing.assert_allclose(
            m.swing_foot_velocity(res.q_plus, res.dq_plus, PARAMS), res.liftoff_velocity, atol=1e-11
        )
        # the impulse is the change of linear momentum (world frame, old stance foot lifting off)
        M = PARAMS.total_mass
        v_minus = m.com_velocity(q, dq, PARAMS)
        v_plus = m.com_velocity(q, res.dq_plus_unlabelled, PARAMS) + res.liftoff_velocity
        np.testing.assert_allclose(M * (v_plus - v_minus), res.impulse, atol=1e-10)
        # an inelastic impact never adds kinetic energy
        assert (
            m.kinetic_energy(res.q_plus, res.dq_plus, PARAMS)
            <= m.kinetic_energy(q, dq, PARAMS) + 1e-10
        )
        np.testing.assert_array_equal(m.relabel(m.relabel(q)), q)


def test_mass_gradients_match_finite_differences(rng):
    q, dq = (x[0] for x in random_states(rng, 1))
    u = np.array([10.0, -5.0, 3.0, 1.0])
    masses = np.array(m.PAPER_MASS_SETS[3])

    def f(mass):
        p = m.from_masses(mass)
        return jnp.concatenate(
            [
                m.forward_dynamics(q, dq, u, p),
                m.stance_force(q, dq, u, p),
                m.impact_map(q, dq, p)[1],
            ]
        )

    J = jax.jacfwd(f)(jnp.asarray(masses))
    J_fd = central_difference(f, masses, eps=1e-5)
    np.testing.assert_allclose(J, J_fd, rtol=1e-6, atol=1e-7)


def test_vmap_over_parameter_sets(rng):
    q, dq = (x[0] for x in random_states(rng, 1))
    u = np.array([10.0, -5.0, 3.0, 1.0])
    masses = jnp.array([m.PAPER_MASS_SETS[k] for k in range(1, 6)])
    batched = jax.vmap(lambda mass: m.forward_dynamics(q, dq, u, m.from_masses(mass)))(masses)
    for k in range(5):
        np.testing.assert_allclose(
            batched[k], m.forward_dynamics(q, dq, u, m.paper_params(k + 1)), rtol=1e-13
        )
    # and over a batch of states with jit
    qs, dqs = random_states(rng, 8)
    out = jax.jit(jax.vmap(m.forward_dynamics, in_axes=(0, 0, None, None)))(qs, dqs, u, PARAMS)
    np.testing.assert_allclose(out[3], m.forward_dynamics(qs[3], dqs[3], u, PARAMS), rtol=1e-12)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(masses=[7, 7, 3, -3, 50]), "masses"),
        (dict(masses=[7, 7, 3, np.nan, 50]), "masses"),
        (dict(masses=[7, 7, 3, 50]), "masses"),
        (dict(lengths=[0.4, 0.4, 0.0, 0.43, 0.77]), "lengths"),
        (dict(lengths=[0.4, 0.4, np.inf, 0.43, 0.77]), "lengths"),
    ],
)
def test_bad_parameters_raise(kwargs, field):
    args = dict(masses=m.PAPER_MASS_SETS[5], lengths=m.PAPER_LENGTHS) | kwargs
    with pytest.raises(ValueError, match=field):
        m.from_masses(**args)


def test_bad_raw_params_and_set():
    with pytest.raises(ValueError, match="inertia"):
        m.BipedParams(
            masses=np.ones(5), lengths=np.ones(5), com=0.5 * np.ones(5), inertia=[1, 1, 1, 1, -1]
        )
    with pytest.raises(ValueError, match="g"):
        m.BipedParams(
            masses=np.ones(5),
            lengths=np.ones(5),
            com=0.5 * np.ones(5),
            inertia=np.ones(5),
            g=np.nan,
        )
    with pytest.raises(ValueError, match="com"):
        m.BipedParams(masses=np.ones(5), lengths=np.ones(5), com=2 * np.ones(5), inertia=np.ones(5))
    with pytest.raises(ValueError, match="mass_set"):
        m.paper_params(6)


def test_params_work_inside_jit():
    f = jax.jit(lambda mass: m.from_masses(mass).total_mass)
    assert float(f(jnp.array(m.PAPER_MASS_SETS[1]))) == pytest.approx(70.0)
