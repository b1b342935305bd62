"""Hock-Schittkowski problems: from the published start, converge to the
published optimum (objective to 1e-6 relative, ``max(1, |f*|)`` scale, or
at most 1e-4 below it: published optima are rounded), to another known local
minimum where the table below says so, or fail as listed.

Every problem of `support/hock_schittkowski.py` runs; a fast set covers each
kind and the rest carry the "slow" marker."""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxbiped  # noqa: F401  (float64)
from jaxbiped.nlp import SolverOptions, minimize
from support.hock_schittkowski import ALL, BY_NUMBER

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
    80,
    99,  # mixed
    26,
    46,  # degenerate (singular Hessian at the solution)
    13,  # LICQ fails at the solution
}

# Problems where the solver, from the published start, converges to another
# local minimum: the objective must match one of the problem's `f_local`.
OTHER_LOCAL = {2, 44, 55, 57, 97, 98, 108}

# Problems the solver does not solve: the status it ends with, and why.
FAILS = {
    13: (
        "acceptable",
        "LICQ fails at the solution (1, 0): no multipliers exist there; the iterates creep "
        "toward it and the solve stops at the acceptable level (see the test below)",
    ),
    109: (
        "max_iterations",
        "scaled as IPOPT scales (at the start as given), the iterates follow IPOPT's for 11 "
        "iterations; then the condensed KKT matrix (Jacobian entries near 200, delta_c near "
        "1e-9: condition number near 1e17) defeats the refinement, the steps are wrong in "
        "many digits and the iterates crawl along the constraints; DenseLUKKTSolver and "
        "DenseLDLKKTSolver solve it (test_nlp_hs_high.py)",
    ),
}


def _rel(f, ref):
    return abs(f - ref) / max(1.0, abs(ref))


#: Problems up to this number run here, the rest in `test_nlp_hs_high.py`: two
#: files, so that pytest-xdist (``--dist loadfile``) gives them to two workers.
SPLIT = 59


def hs_params(low=0, high=SPLIT):
    for p in ALL:
        if not low <= p.number <= high:
            continue
        marks = () if p.number in FAST else (pytest.mark.slow,)
        yield pytest.param(p, id=f"hs{p.number:03d}-{p.kind}", marks=marks)


def _solve(prob, **options):
    fun, eq, ineq = prob.jax_fns()
    lo, up = prob.bounds()
    opt = SolverOptions(**options)
    return minimize(fun, jnp.asarray(prob.x0), eq=eq, ineq=ineq, lower=lo, upper=up, options=opt)


def check_problem(prob):
    """Solve `prob` and check its outcome against the tables above."""
    res = _solve(prob)
    if prob.number in FAILS:  # it fails as listed (a change of outcome fails the test)
        status, why = FAILS[prob.number]
        assert res.status_name == status and not bool(res.converged), res.status_name
        pytest.xfail(why)
    assert res.status_name == "converged", (res.status_name, int(res.iterations))
    assert bool(res.converged)
    assert float(res.max_violation) <= 1e-9
    assert float(res.kkt_residual) <= 1e-8
    f = float(res.fun)
    if prob.number in OTHER_LOCAL:
        assert min(_rel(f, v) for v in prob.f_local) <= 1e-6, (f, prob.f_local)
        assert _rel(f, prob.f_star) > 1e-6  # not the published point after all
    else:  # or below it by 1e-4 at most (a rounded published value): feasible, checked above
        assert _rel(f, prob.f_star) <= 1e-6 or (f < prob.f_star and _rel(f, prob.f_star) <= 1e-4), (
            f,
            prob.f_star,
        )


@pytest.mark.parametrize("prob", list(hs_params()))
def test_hs_problem(prob):
    check_problem(prob)


def test_hs13_ends_quickly_with_an_honest_status():
    """HS13's solution (1, 0) has no multipliers (LICQ fails): the iterates
    creep toward it with growing multipliers.  The solve stops at the
    acceptable level once it reaches the smallest barrier parameter, long
    before max_iter, and does not claim convergence; with the acceptable
    test off it runs to the iteration limit."""
    p = BY_NUMBER[13]
    res = _solve(p)
    assert res.status_name == "acceptable", res.status_name
    assert not bool(res.converged)
    assert int(res.iterations) < 250
    assert float(res.max_violation) <= 1e-2
    off = _solve(p, acceptable_iter=0, max_iter=300)
    assert off.status_name == "max_iterations"


def test_problem_transcriptions_are_consistent():
    """Each transcribed problem is well formed: unique numbers, every FAST,
    OTHER_LOCAL and FAILS number exists (a typo would drop a problem from the
    fast run silently), every OTHER_LOCAL problem has a local minimum value
    that differs from its published optimum, bounds of the right length with
    lower <= upper, a kind that matches its constraints, and finite values of
    the right shapes at the published start."""
    numbers = [p.number for p in ALL]
    assert len(numbers) == len(set(numbers))
    assert len(numbers) > 100
    for table in (FAST, OTHER_LOCAL, FAILS):
        assert set(table) <= set(numbers), sorted(set(table) - set(numbers))
    assert not set(OTHER_LOCAL) & set(FAILS)
    for k in OTHER_LOCAL:
        p = BY_NUMBER[k]
        assert p.f_local and all(_rel(v, p.f_star) > 1e-6 for v in p.f_local), k
    # The kinds: "bounds" only bounds, "eq" only equalities, "ineq"
    # inequalities (bounds allowed), "mixed" equalities with inequalities or
    # bounds; "degenerate" is named for its solution, not its constraints.
    kind_of = {
        frozenset({"bounds"}): "bounds",
        frozenset({"eq"}): "eq",
        frozenset({"ineq"}): "ineq",
        frozenset({"ineq", "bounds"}): "ineq",
    }
    for p in ALL:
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
    assert {"bounds", "eq", "ineq", "mixed", "degenerate"} <= {p.kind for p in ALL}
