"""dCOT*/dm by implicit differentiation against central differences of re-solved optima."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbiped as jb
from jaxbiped.codesign import optimal_cot
from jaxbiped.model import PAPER_MASS_SETS

SPEC = jb.GaitSpec(knots=12, exempt=2)


def test_optimal_cot_gradient_matches_finite_differences():
    m5 = jnp.array(PAPER_MASS_SETS[5], float)
    base = jb.optimize(jb.from_masses(m5), SPEC)
    assert base.converged, base.message()

    def f(m):
        return optimal_cot(m, base)

    grad = np.asarray(jax.jacfwd(lambda m: f(m)[0])(m5))
    h = 1e-3  # kg; the active set stays put (the re-solves converge in a few iterations)
    fd = np.zeros(5)
    for i in range(5):
        e = jnp.zeros(5).at[i].set(h)
        (vp, rp), (vm, rm) = f(m5 + e), f(m5 - e)
        assert bool(rp.converged) and bool(rm.converged)
        fd[i] = (float(vp) - float(vm)) / (2 * h)
    # relative to the largest component: the torso entry is 5x smaller than the rest
    np.testing.assert_allclose(grad, fd, rtol=0, atol=1e-4 * np.max(np.abs(fd)))
    assert np.max(np.abs(fd)) > 1e-4  # a real slope, not two zeros agreeing


def test_optimal_cot_bad_input():
    with pytest.raises(ValueError, match="warm"):
        optimal_cot(jnp.ones(5), None)
