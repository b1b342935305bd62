"""Fraction to the boundary and the push of the start point into the bounds
(jaxbiped.nlp.ipm.line_search, .initialisation)."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxbiped.nlp import SolverOptions
from jaxbiped.nlp._minimize import _Spec
from jaxbiped.nlp.ipm.initialisation import constraint_scale, initial_state, scaling_factors
from jaxbiped.nlp.ipm.line_search import fraction_to_boundary, fraction_to_boundary_dual
from jaxbiped.nlp.ipm.problem import make_problem


def _problem(lower, upper, m_in=0):
    n = len(lower)
    spec = _Spec(lambda x: jnp.sum(x), None, None, n, 0, m_in)
    return make_problem(
        spec, (), jnp.asarray(lower, jnp.float64), jnp.asarray(upper, jnp.float64), 1e-9
    )


LOWER = [-1.0, 0.0, -np.inf, 2.0, -np.inf]
UPPER = [1.0, np.inf, 5.0, 2.5, np.inf]


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("tau", [0.99, 0.995, 1.0 - 1e-8])
def test_primal_step_keeps_the_iterate_interior(seed, tau):
    p = _problem(LOWER, UPPER, m_in=2)
    rng = np.random.default_rng(seed)
    zl, zu = np.asarray(p.zl), np.asarray(p.zu)
    lo = np.where(np.isfinite(zl), zl, -10.0)
    hi = np.where(np.isfinite(zu), zu, 10.0)
    z = lo + (hi - lo) * rng.uniform(0.05, 0.95, lo.shape)
    d = 10.0 ** rng.uniform(-2, 3, z.shape) * rng.choice([-1.0, 1.0], z.shape)
    dL, dU = p.distances(jnp.asarray(z))
    a = float(fraction_to_boundary(p, jnp.asarray(d), dL, dU, tau))
    assert 0.0 < a <= 1.0
    zn = z + a * d
    dLn, dUn = (np.asarray(v) for v in p.distances(jnp.asarray(zn)))
    fin_l, fin_u = np.isfinite(zl), np.isfinite(zu)
    keep = 1.0 - tau
    slack = 1e-14 * (1.0 + np.abs(z) + a * np.abs(d))  # round-off of z + a d
    assert np.all(dLn[fin_l] > 0) and np.all(dUn[fin_u] > 0)
    assert np.all(dLn[fin_l] >= keep * np.asarray(dL)[fin_l] - slack[fin_l])
    assert np.all(dUn[fin_u] >= keep * np.asarray(dU)[fin_u] - slack[fin_u])
    if a < 1.0:  # some bound is then exactly at the fraction
        tight = np.concatenate(
            [(dLn - keep * np.asarray(dL))[fin_l], (dUn - keep * np.asarray(dU))[fin_u]]
        )
        assert np.min(np.abs(tight)) <= 1e-9 * max(1.0, np.max(np.abs(z)))


def test_infinite_bounds_do_not_limit_the_step():
    p = _problem([-np.inf, -np.inf], [np.inf, np.inf])
    dL, dU = p.distances(jnp.zeros(2))
    assert float(fraction_to_boundary(p, jnp.asarray([-1e6, 1e6]), dL, dU, 0.99)) == 1.0


@pytest.mark.parametrize("seed", range(5))
def test_dual_step_keeps_multipliers_positive(seed):
    rng = np.random.default_rng(seed)
    z = 10.0 ** rng.uniform(-6, 2, 7)
    dz = 10.0 ** rng.uniform(-6, 3, 7) * rng.choice([-1.0, 1.0], 7)
    mask = jnp.asarray(rng.uniform(size=7) < 0.8)
    tau = 0.99
    a = float(fraction_to_boundary_dual(jnp.asarray(z), jnp.asarray(dz), mask, tau))
    assert 0.0 < a <= 1.0
    zn = z + a * dz
    m = np.asarray(mask)
    assert np.all(zn[m] >= (1 - tau) * z[m] * (1 - 1e-12))


@pytest.mark.parametrize(
    "x0", [[-5.0, -1.0, 3.0, 0.0], [0.5, 7.0, 3.0, 1e3], [1.0, -1.0 + 1e-12, 3.0, -2.0]]
)
def test_start_point_is_pushed_into_the_interior(x0):
    p = _problem([0.0, -1.0, 3.0, -np.inf], [1.0, np.inf, 3.0, np.inf])
    opt = SolverOptions()
    start, st = initial_state(p, opt, jnp.asarray(x0), None, None, None)
    z, x0 = np.asarray(st.z), np.asarray(x0)
    push = opt.bound_push
    # at least bound_push (relative) off each bound; a fixed variable stays
    # within its relaxation of 0.1 * feas_tol
    assert push * 1.0 <= z[0] - 0.0 + 1e-15 and z[0] <= 1.0 - push * 1.0 + 1e-15
    assert z[1] >= -1.0 + push - 1e-15
    assert abs(z[2] - 3.0) <= 0.1 * opt.feas_tol
    assert z[3] == x0[3]  # free: unchanged
    inside = (x0[:2] >= np.array([push, -1.0 + push])) & (x0[:2] <= np.array([1 - push, np.inf]))
    np.testing.assert_array_equal(z[:2][inside], x0[:2][inside])  # already inside: kept
    assert bool(start.moved) == (not np.array_equal(z, x0))


def test_rows_are_scaled_at_the_start_as_given():
    """As IPOPT scales: the constraint rows' gradient-based factors come from
    the Jacobian at x0 as given, not at x0 pushed into the bounds. The row
    c(x) = 100 x^2 - 1 has derivative 0 at x0 = 0 (factor 1) and about 200 at
    the start pushed above the bound x >= 1 (factor about 0.5)."""
    spec = _Spec(lambda x: jnp.sum(x), lambda x: 100.0 * x**2 - 1.0, None, 1, 1, 0)
    p = make_problem(spec, (), jnp.asarray([1.0]), jnp.asarray([np.inf]), 1e-9)
    opt = SolverOptions()
    start, st = initial_state(p, opt, jnp.asarray([0.0]), None, None, None)
    assert bool(start.moved)
    J_pushed = opt.derivatives.jacobian(p.constraints, st.z)
    g_pushed = opt.derivatives.gradient(p.objective, st.z)
    assert float(constraint_scale(opt, J_pushed)[0]) < 0.6  # what the pushed start would give
    _, Dc = scaling_factors(start, opt, g_pushed, J_pushed)
    np.testing.assert_array_equal(np.asarray(Dc), [1.0])
