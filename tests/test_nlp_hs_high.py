"""Hock-Schittkowski problems above `test_nlp_hs.SPLIT`, checked as in `test_nlp_hs`."""

import pytest
from test_nlp_hs import SPLIT, _rel, _solve, check_problem, hs_params

from jaxbiped.nlp import DenseLUKKTSolver
from support.hock_schittkowski import BY_NUMBER


@pytest.mark.parametrize("prob", list(hs_params(low=SPLIT + 1, high=10**6)))
def test_hs_problem(prob):
    check_problem(prob)


def test_hs109_solves_with_the_unreduced_lu():
    """HS109, a failure with the default dense solver (`test_nlp_hs.FAILS`),
    converges to the published optimum when the KKT system is solved by an
    LU of the unreduced matrix."""
    p = BY_NUMBER[109]
    res = _solve(p, kkt_solver=DenseLUKKTSolver())
    assert res.status_name == "converged", (res.status_name, int(res.iterations))
    assert float(res.max_violation) <= 1e-9
    assert _rel(float(res.fun), p.f_star) <= 1e-6
