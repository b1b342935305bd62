"""Hock-Schittkowski problems: converge from the published start to the
published optimum (objective to 1e-6 relative, ``max(1, |f*|)`` scale)."""

import jax.numpy as jnp
import numpy as np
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


def test_problem_transcriptions_are_consistent():
    """Each transcribed problem is well formed: unique numbers, every FAST
    number exists (a typo would drop a problem from the fast run silently),
    bounds of the right length with lower <= upper, a kind that matches its
    constraints, and finite values of the right shapes at the published start."""
    numbers = [p.number for p in PROBLEMS]
    assert len(numbers) == len(set(numbers))
    assert set(FAST) <= set(numbers), sorted(set(FAST) - set(numbers))
    # The kinds: "bounds" only bounds, "eq" only equalities, "ineq"
    # inequalities (bounds allowed), "mixed" equalities with inequalities or
    # bounds; "degenerate" is named for its solution, not its constraints.
    kind_of = {
        frozenset({"bounds"}): "bounds",
        frozenset({"eq"}): "eq",
        frozenset({"ineq"}): "ineq",
        frozenset({"ineq", "bounds"}): "ineq",
    }
    for p in PROBLEMS:
        lo, up = p.bounds()
        assert lo.shape == up.shape == (p.n,), p.number
        assert np.all(lo <= up), p.number
        present = {"eq"} if p.eq is not None else set()
        present |= {"ineq"} if p.ineq is not None else set()
        present |= {"bounds"} if np.any(np.isfinite(lo) | np.isfinite(up)) else set()
        if p.kind != "degenerate":
            want = kind_of.get(frozenset(present), "mixed" if "eq" in present else None)
            assert p.kind == want, (p.number, p.kind, sorted(present))
        fun, eq, ineq = p.jax_fns()
        x0 = jnp.asarray(p.x0)
        assert jnp.shape(fun(x0)) == () and bool(jnp.isfinite(fun(x0))), p.number
        for g in (eq, ineq):
            if g is not None:
                v = g(x0)
                assert v.ndim == 1 and v.size >= 1 and bool(jnp.all(jnp.isfinite(v))), p.number
    assert {"bounds", "eq", "ineq", "mixed", "degenerate"} <= {p.kind for p in PROBLEMS}
