"""The collocation transcription of the walking problem."""

import dataclasses

import diffrax
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxbiped import model as m
from jaxbiped.gait import GaitData, GaitSpec, default_guess
from jaxbiped.gait import transcription as tr

PARAMS = m.paper_params(5)


def _exact_trajectory(spec, u_of_interval):
    """Integrate the model exactly (to 1e-12) under the zero-order-hold torque profile."""
    x0 = jnp.array([3.4, 2.9, -0.3, -0.3, 0.05, -1.0, 1.2, 0.4, -0.8, 0.1])
    h = spec.duration / spec.knots
    term = diffrax.ODETerm(lambda t, x, u: m.state_derivative(x, u, PARAMS))

    def one(x, u):
        sol = diffrax.diffeqsolve(
            term,
            diffrax.Dopri8(),
            0.0,
            h,
            h / 4,
            x,
            args=u,
            max_steps=10_000,
            stepsize_controller=diffrax.PIDController(rtol=1e-13, atol=1e-13),
        )
        x1 = sol.ys[-1]
        return x1, x1

    us = jnp.stack([u_of_interval(k * h) for k in range(spec.knots)])
    _, xs = jax.lax.scan(one, x0, us)
    xs = jnp.concatenate([x0[None], xs])
    return tr.Trajectory(q=xs[:, :5], dq=xs[:, 5:], u=us)


@pytest.mark.parametrize("scheme, order", [("trapezoid_zoh", 3), ("backward_euler", 2)])
def test_defects_vanish_at_the_schemes_order(scheme, order):
    """On an exact solution each interval's defect is the local error, O(h^(p+1))."""
    u = lambda t: jnp.array([20.0 * jnp.sin(9 * t), -10.0, 5.0 * t, 3.0])
    errs = []
    ks = (10, 20, 40)
    for n in ks:
        spec = GaitSpec(duration=0.25, knots=n, exempt=2, scheme=scheme)
        traj = _exact_trajectory(spec, u)
        d = tr.defects(traj, GaitData.make(PARAMS, spec), spec)
        errs.append(float(jnp.max(jnp.abs(d))))
    slope = -np.polyfit(np.log(ks), np.log(errs), 1)[0]
    assert abs(slope - order) < 0.3, (errs, slope)


def test_default_guess_is_symmetric_and_meets_the_end_constraints():
    spec = GaitSpec()
    g = default_guess(PARAMS, spec)
    np.testing.assert_allclose(m.relabel(g.q[-1]), g.q[0], atol=1e-12)
    feet = tr.foot_heights(g, GaitData.make(PARAMS, spec))
    np.testing.assert_allclose(feet[0], [-0.6, 0.0], atol=1e-12)
    np.testing.assert_allclose(feet[-1], [0.6, 0.0], atol=1e-12)
    assert np.all(np.asarray(g.q[1:-1, 3]) < 0), "the swing knee flexes (negative angle)"
    # velocities are the time derivative of the positions: the trapezoid q-defects
    # are then its O(h^3) truncation error and fall 8x when h halves
    err = []
    for n in (240, 480):  # asymptotic regime
        s = GaitSpec(knots=n)
        d = tr.defects(default_guess(PARAMS, s), GaitData.make(PARAMS, s), s)
        err.append(float(jnp.max(jnp.abs(d[:, :5]))))
    assert 6.5 < err[0] / err[1] < 9.0, err


def test_labels_cover_every_row():
    for spec in (GaitSpec(), GaitSpec(friction=0.25, redundant_constraints=True, knots=20)):
        data = GaitData.make(PARAMS, spec)
        z = tr.flatten(default_guess(PARAMS, spec))
        le, li = tr.constraint_labels(spec)
        assert len(le) == tr.equality(z, data, spec).size
        assert len(li) == tr.inequality(z, data, spec).size
        assert len(set(le)) == len(le) and len(set(li)) == len(li)
    # the redundant constraints add exactly the start position and two height rows
    base, full = GaitSpec(knots=20), GaitSpec(knots=20, redundant_constraints=True)
    assert len(tr.constraint_labels(full)[0]) == len(tr.constraint_labels(base)[0]) + 2
    assert len(tr.constraint_labels(full)[1]) == len(tr.constraint_labels(base)[1]) + 2


def test_max_violation_covers_the_redundant_constraints():
    spec = GaitSpec(knots=20)
    data = GaitData.make(PARAMS, spec)
    g = default_guess(PARAMS, spec)
    # move the first posture so only the (omitted) start-position constraint breaks
    shifted = dataclasses.replace(g, q=g.q.at[0, 1].add(0.3))
    full = dataclasses.replace(spec, redundant_constraints=True)
    start = tr._blocks(shifted, data, full)[0]["swing foot at start"]
    assert tr.max_violation_all(shifted, data, spec) >= float(jnp.max(jnp.abs(start))) > 0.05


def test_cot_regularised_bounds_the_exact_value():
    spec = GaitSpec(knots=20)
    data = GaitData.make(PARAMS, spec)
    g = default_guess(PARAMS, spec)
    g = dataclasses.replace(g, u=jnp.full_like(g.u, 7.0))
    exact = tr.cot_unregularised(g, data, spec)
    reg = tr.cot(g, data, spec)
    assert exact < reg < exact + 2 * 4 * 20 * 0.1 * data.duration / 20 / (70 * 9.81 * 0.6) + 1e-12
    np.testing.assert_allclose(tr.cot(g, data, spec, eps2=0.0), exact, rtol=1e-12)


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(duration=0.0), "duration"),
        (dict(duration=-1.0), "duration"),
        (dict(knots=5), "knots"),
        (dict(scheme="rk4"), "scheme"),
        (dict(cost="energy"), "cost"),
        (dict(stride=float("nan")), "stride"),
        (dict(friction=-0.2), "friction"),
        (dict(eps2=0.0), "eps2"),
    ],
)
def test_bad_spec_raises(kwargs, field):
    with pytest.raises(ValueError, match=field):
        GaitSpec(**kwargs)
