"""Hock-Schittkowski problems above `test_nlp_hs.SPLIT`, checked as in `test_nlp_hs`."""

import pytest
from test_nlp_hs import SPLIT, check_problem, hs_params


@pytest.mark.parametrize("prob", list(hs_params(low=SPLIT + 1, high=10**6)))
def test_hs_problem(prob):
    check_problem(prob)
