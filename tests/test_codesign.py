"""dCOT*/dm by implicit differentiation (and by the envelope theorem) against
central differences of re-solved optima: relative 1e-4 per component, at a
point where the active set does not change (the re-solves converge in a few
iterations from the optimum)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbiped as jb
from jaxbiped.codesign import optimal_cot, optimal_cot_gradient
from jaxbiped.model import PAPER_MASS_SETS

SPEC = jb.GaitSpec(knots=12, exempt=1)  # the CLI's exempt for N = 12


def test_optimal_cot_gradient_matches_finite_differences(set5_n12):
    m5 = jnp.array(PAPER_MASS_SETS[5], float)
    base = set5_n12
    assert base.spec == SPEC

    def f(m):
        return optimal_cot(m, base)

    grad = np.asarray(jax.jacfwd(lambda m: f(m)[0])(m5))
    h = 1e-3  # kg; the active set stays put (the re-solves converge in a few iterations)
    fd = np.zeros(5)
    for i in range(5):
        e = jnp.zeros(5).at[i].set(h)
        (v_plus, r_plus), (v_minus, r_minus) = f(m5 + e), f(m5 - e)
        assert bool(r_plus.converged) and bool(r_minus.converged)
        fd[i] = (float(v_plus) - float(v_minus)) / (2 * h)
    # relative 1e-4, component by component
    np.testing.assert_allclose(grad, fd, rtol=1e-4, atol=0)
    assert np.min(np.abs(fd)) > 1e-5  # real slopes, not zeros agreeing
    # the envelope theorem (Lagrangian partial derivative, no linear solve) at the optimum
    np.testing.assert_allclose(np.asarray(optimal_cot_gradient(base)), fd, rtol=1e-4, atol=0)


def test_optimal_cot_bad_input():
    with pytest.raises(ValueError, match="warm"):
        optimal_cot(jnp.ones(5), None)
