"""Hock-Schittkowski problems: converge from the published start to the
published optimum (objective to 1e-6 relative, ``max(1, |f*|)`` scale)."""

import jax.numpy as jnp
import pytest

import jaxbiped  # noqa: F401  (float64)
from jaxbiped.nlp import minimize
from support.hock_schittkowski import PROBLEMS

# A fast default set covering bound-only, equality, inequality, mixed and
# degenerate problems; the rest run under the "slow" marker.
FAST = {
    1,
    3,
    4,
    5,
    38,
    45,  # bounds
    6,
    7,
    27,
    40,
    42,
    78,
    79,  # equalities
    10,
    11,
    18,
    24,
    29,
    34,
    43,
    76,  # inequalities
    14,
    32,
    41,
    71,
    80,  # mixed
    26,
    46,
}  # degenerate (singular Hessian at the solution)


def _params():
    for p in PROBLEMS:
        marks = () if p.number in FAST else (pytest.mark.slow,)
        yield pytest.param(p, id=f"hs{p.number:03d}-{p.kind}", marks=marks)


@pytest.mark.parametrize("prob", list(_params()))
def test_hs_problem(prob):
    fun, eq, ineq = prob.jax_fns()
    lo, up = prob.bounds()
    res = minimize(fun, jnp.asarray(prob.x0), eq=eq, ineq=ineq, lower=lo, upper=up)
    assert res.status_name == "converged", (res.status_name, int(res.iterations))
    assert bool(res.converged)
    assert float(res.max_violation) <= 1e-9
    assert float(res.kkt_residual) <= 1e-8
    rel = abs(float(res.fun) - prob.f_star) / max(1.0, abs(prob.f_star))
    assert rel <= 1e-6, (float(res.fun), prob.f_star)


def test_problem_set_coverage():
    kinds = {p.kind for p in PROBLEMS}
    assert {"bounds", "eq", "ineq", "mixed", "degenerate"} <= kinds
    assert len(PROBLEMS) >= 25 and len(FAST) >= 25
    assert 71 in {p.number for p in PROBLEMS}
