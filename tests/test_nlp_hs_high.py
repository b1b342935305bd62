"""Hock-Schittkowski problems above `test_nlp_hs.SPLIT`, checked as in `test_nlp_hs`."""

import pytest
from test_nlp_hs import SPLIT, _rel, _solve, check_problem, hs_params

from jaxbiped.nlp import DenseLUKKTSolver
from jaxbiped.nlp.block_ldl import DenseLDLKKTSolver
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


@pytest.mark.parametrize("number", [109, 57])
def test_unreduced_ldl_solves_hs109_and_keeps_hs57(number):
    """The unreduced LDL^T, which condenses nothing, converges on HS109 (a
    failure of the default) to the published optimum, and on HS57 (where the
    LU ends `acceptable`) to the local minimum the default reaches."""
    p = BY_NUMBER[number]
    res = _solve(p, kkt_solver=DenseLDLKKTSolver())
    assert res.status_name == "converged", (res.status_name, int(res.iterations))
    assert float(res.max_violation) <= 1e-9
    target = p.f_star if number == 109 else p.f_local[0]
    assert _rel(float(res.fun), target) <= 1e-6
