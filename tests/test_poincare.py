"""`poincare.newton_fixed_point` on maps with a known fixed point and Jacobian."""

import jax
import jax.numpy as jnp
import numpy as np

import jaxbiped  # noqa: F401  (float64)
from jaxbiped.poincare import newton_fixed_point

A = jnp.array([[0.5, 0.2, 0.0], [-0.1, 0.3, 0.4], [0.0, 0.2, -0.6]])
B = jnp.array([1.0, -2.0, 0.5])
X_STAR = jnp.linalg.solve(jnp.eye(3) - A, B)


def nonlinear(x, scale):
    # fixed point X_STAR, Jacobian A there; the cubic term keeps Newton honest
    y = A @ x + B + scale * (x - X_STAR) ** 3
    return (y, jnp.sum(y**2)), {"calls": jnp.ones(())}


def test_converges_with_the_jacobian_at_the_solution():
    r = newton_fixed_point(nonlinear, X_STAR + 0.3, 1.0, tol=1e-12, max_steps=30)
    assert bool(r.converged)
    np.testing.assert_allclose(r.x, X_STAR, rtol=0, atol=1e-12)
    (y, s), (J, ds) = r.outputs, r.jacobian
    np.testing.assert_allclose(y, X_STAR, atol=1e-12)  # the outputs are at r.x
    np.testing.assert_allclose(s, jnp.sum(y**2), rtol=1e-15)
    np.testing.assert_allclose(J, A, atol=1e-10)
    np.testing.assert_allclose(ds, 2 * A.T @ X_STAR, atol=1e-9)  # d|P|^2/dx = 2 J^T P
    # quadratic convergence: a handful of linearisations, the last at the solution
    assert 3 <= int(r.steps) <= 8
    assert float(r.aux["calls"]) == 1.0


def test_a_non_finite_map_fails_and_keeps_a_finite_iterate():
    def blows_up(x, _):
        y = jnp.where(x[0] > 0.9, jnp.nan, A @ x + B)
        return (y,), None

    r = newton_fixed_point(blows_up, jnp.ones(3), None, tol=1e-12, max_steps=30)
    assert not bool(r.converged)
    assert np.all(np.isfinite(r.x))
    assert int(r.steps) == 1


def test_step_limit_is_not_convergence():
    r = newton_fixed_point(nonlinear, X_STAR + 5.0, 1.0, tol=1e-12, max_steps=2)
    assert not bool(r.converged)
    assert int(r.steps) == 3  # max_steps steps, each followed by a linearisation
    # the outputs are those of the last iterate, not of one before it
    np.testing.assert_array_equal(r.outputs[0], nonlinear(r.x, 1.0)[0][0])


def test_a_start_at_the_fixed_point_costs_one_linearisation():
    r = newton_fixed_point(nonlinear, X_STAR, 1.0, tol=1e-12, max_steps=30)
    assert bool(r.converged) and int(r.steps) == 1
    np.testing.assert_array_equal(r.x, X_STAR)


def test_vmapped_lanes_match_single_solves():
    starts = X_STAR + jnp.array([[0.3, 0.0, 0.0], [2.0, -1.0, 0.5], [0.0, 0.0, 0.0]])
    batched = jax.vmap(lambda x: newton_fixed_point(nonlinear, x, 1.0, tol=1e-12, max_steps=30))(
        starts
    )
    for i, x0 in enumerate(starts):
        one = newton_fixed_point(nonlinear, x0, 1.0, tol=1e-12, max_steps=30)
        assert int(batched.steps[i]) == int(one.steps)
        np.testing.assert_array_equal(batched.x[i], one.x)
