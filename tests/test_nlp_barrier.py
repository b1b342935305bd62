"""The monotone barrier update (jaxbiped.nlp.ipm.barrier)."""

import itertools

import jax.numpy as jnp
import numpy as np
import pytest

from jaxbiped.nlp import SolverOptions
from jaxbiped.nlp.ipm.barrier import barrier_floor, decreased, update_barrier

OPT = SolverOptions()


def test_floor_is_below_both_tolerances():
    opt = SolverOptions(tol=1e-6, compl_inf_tol=1e-7)
    assert barrier_floor(opt) == pytest.approx(1e-8)
    assert barrier_floor(OPT) == pytest.approx(min(OPT.tol, OPT.compl_inf_tol) / 10)


@pytest.mark.parametrize("mu", np.logspace(-9.5, 2, 25))
def test_one_decrease_is_monotone_and_floored(mu):
    new = float(decreased(jnp.asarray(mu), OPT))
    floor = barrier_floor(OPT)
    assert new >= floor
    if mu > floor:
        assert new < mu
    expect = max(floor, min(OPT.kappa_mu * mu, mu**OPT.theta_mu))
    assert new == pytest.approx(expect, rel=1e-14)


def test_linear_then_superlinear():
    # mu = 0.1: kappa_mu * mu = 0.02 < mu^1.5 = 0.0316 (linear regime)
    assert float(decreased(jnp.asarray(0.1), OPT)) == pytest.approx(0.02)
    # mu = 1e-3: mu^1.5 = 3.2e-5 < 2e-4 (superlinear regime)
    assert float(decreased(jnp.asarray(1e-3), OPT)) == pytest.approx(1e-3**1.5)


def test_no_decrease_while_the_barrier_problem_is_unsolved():
    mu = jnp.asarray(0.1)
    # E_mu above kappa_eps * mu: keep mu
    assert float(update_barrier(mu, lambda m: 10.0 * OPT.kappa_eps * m + 1.0, OPT)) == 0.1


def test_solved_barrier_problems_decrease_to_the_floor():
    # E_mu = 0: every decrease allowed, at most 8 per call, never below the floor
    mu, seen = jnp.asarray(0.1), [0.1]
    for _ in range(5):
        mu = update_barrier(mu, lambda m: 0.0 * m, OPT)
        seen.append(float(mu))
    assert all(b <= a for a, b in itertools.pairwise(seen))
    assert seen[-1] == pytest.approx(barrier_floor(OPT))
    # one call makes at most 8 decreases
    m8 = 0.1
    for _ in range(8):
        m8 = max(barrier_floor(OPT), min(OPT.kappa_mu * m8, m8**OPT.theta_mu))
    assert seen[1] == pytest.approx(m8, rel=1e-12)


def test_decreases_stop_at_the_first_unsolved_barrier_problem():
    # E_mu = 1e-3 <= kappa_eps * mu only while mu >= 1e-4
    mu = float(update_barrier(jnp.asarray(0.1), lambda m: 1e-3 + 0.0 * m, OPT))
    expect = 0.1
    while 1e-3 <= OPT.kappa_eps * expect:
        expect = max(barrier_floor(OPT), min(OPT.kappa_mu * expect, expect**OPT.theta_mu))
    assert mu == pytest.approx(expect, rel=1e-12)
    assert 1e-3 > OPT.kappa_eps * mu
