"""Optimality measures and termination tests (jaxbiped.nlp.ipm.termination)."""

import types

import jax.numpy as jnp
import pytest

from jaxbiped.nlp import SolverOptions, Status
from jaxbiped.nlp._minimize import _Spec
from jaxbiped.nlp.ipm.barrier import barrier_floor
from jaxbiped.nlp.ipm.problem import make_problem
from jaxbiped.nlp.ipm.termination import (
    acceptable,
    acceptable_count,
    converged,
    optimality_measures,
    stop_status,
)

OPT = SolverOptions()


def _point(zl_mult, shift=0.0, y=(0.0,), c=(0.0,)):
    """min x0^2 + x1 s.t. x1 >= 0 (bound) at x = (0, 1e-9 + shift): the
    gradient is (0, 1), balanced by the bound multiplier zl_mult."""
    spec = _Spec(lambda x: x[0] ** 2 + x[1], lambda x: x[:1] * 0.0, None, 2, 1, 0)
    p = make_problem(
        spec, (), jnp.asarray([-jnp.inf, 0.0]), jnp.asarray([jnp.inf, jnp.inf]), OPT.feas_tol
    )
    z = jnp.asarray([0.0, 1e-9 + shift])
    st = types.SimpleNamespace(
        y=jnp.asarray(y),
        z_lower=jnp.asarray([0.0, zl_mult]),
        z_upper=jnp.zeros(2),
        c=jnp.asarray(c),
    )
    g = jnp.asarray([0.0, 1.0])
    dL, dU = p.distances(z)
    meas = optimality_measures(p, OPT, st, g, jnp.zeros(2), dL, dU)
    return p, z, meas


def test_converges_at_a_kkt_point():
    p, z, meas = _point(1.0)
    assert float(meas.error(0.0)) <= OPT.tol
    viol = p.violation(z, jnp.zeros(1), jnp.ones(1))
    assert bool(converged(meas, viol, 1.0, OPT))


@pytest.mark.parametrize("case", ["dual", "primal", "compl", "feas"])
def test_does_not_converge_when_a_measure_fails(case):
    zl = 1.0 - 1e-6 if case == "dual" else 1.0
    shift = 1e-3 if case == "compl" else 0.0
    c = (1e-6,) if case == "primal" else (0.0,)
    p, z, meas = _point(zl, shift=shift, c=c)
    viol = p.violation(z, jnp.asarray(c), jnp.ones(1))
    if case == "feas":  # the original constraint violated beyond feas_tol
        viol = jnp.asarray(10 * OPT.feas_tol)
    assert not bool(converged(meas, viol, 1.0, OPT))


def test_the_dual_error_is_scaled_by_the_multipliers():
    # |grad L| = 1e-7 > tol, but with multipliers of size 1e4 s_d = 1e4/s_max
    # divides it below tol: the scaled test passes, the unscaled one too
    # (dual_inf_tol = 1), so the point counts as converged
    _, _, meas = _point(1.0 - 1e-7, y=(1e4,))
    assert float(meas.dual) == pytest.approx(1e-7)
    assert float(meas.dual_scale) > 1.0
    assert float(meas.error(0.0)) <= OPT.tol
    assert bool(converged(meas, jnp.asarray(0.0), 1.0, OPT))
    # the unscaled dual tolerance still applies
    assert not bool(converged(meas, jnp.asarray(0.0), 1.0, SolverOptions(dual_inf_tol=1e-8)))


def test_barrier_error_measures_complementarity_against_mu():
    _, _, meas = _point(1.0, shift=1e-3 - 1e-9)  # zl * x1 = 1e-3
    assert float(meas.complementarity(1e-3)) == pytest.approx(0.0, abs=1e-15)
    assert float(meas.complementarity(0.0)) == pytest.approx(1e-3)


def test_stop_status_precedence():
    z = jnp.zeros(2)
    T, F = jnp.asarray(True), jnp.asarray(False)
    it = jnp.asarray(OPT.max_iter)
    assert int(stop_status(T, F, z, it, OPT)) == Status.CONVERGED
    assert int(stop_status(F, F, z + 1e21, it, OPT)) == Status.NONFINITE
    assert int(stop_status(F, T, z + 1e21, it, OPT)) == Status.DIVERGING
    assert int(stop_status(F, T, z, it, OPT)) == Status.MAX_ITERATIONS
    assert int(stop_status(F, T, z, it - 1, OPT)) == Status.RUNNING


def test_acceptable_level_is_looser_than_convergence():
    # |grad L| = 1e-7: above tol (s_d = 1 here), below acceptable_tol
    p, z, meas = _point(1.0 - 1e-7)
    viol = p.violation(z, jnp.zeros(1), jnp.ones(1))
    assert not bool(converged(meas, viol, 1.0, OPT))
    assert bool(acceptable(meas, viol, 1.0, OPT))
    # each acceptable tolerance applies
    assert not bool(acceptable(meas, viol, 1.0, SolverOptions(acceptable_tol=1e-8)))
    assert not bool(acceptable(meas, jnp.asarray(0.1), 1.0, OPT))  # violation > 1e-2
    _, _, far = _point(1.0, shift=0.1)  # complementarity 0.1 > 1e-2
    assert not bool(acceptable(far, viol, 1.0, SolverOptions(acceptable_tol=1.0)))


def test_the_acceptable_run_counts_only_floor_iterates():
    T, F = jnp.asarray(True), jnp.asarray(False)
    c = jnp.asarray(4)
    assert int(acceptable_count(c, T, T, T)) == 5
    assert int(acceptable_count(c, T, F, T)) == 0  # mu above its floor
    assert int(acceptable_count(c, F, T, T)) == 0  # not acceptable: the run restarts
    assert int(acceptable_count(c, F, T, F)) == 4  # restoration / estimate: not counted


def test_stop_status_acceptable_after_the_run():
    z = jnp.zeros(2)
    T, F = jnp.asarray(True), jnp.asarray(False)
    it, k = jnp.asarray(3), OPT.acceptable_iter
    assert int(stop_status(F, T, z, it, OPT, k)) == Status.ACCEPTABLE
    assert int(stop_status(F, T, z, it, OPT, k - 1)) == Status.RUNNING
    assert int(stop_status(T, T, z, it, OPT, k)) == Status.CONVERGED  # converged first
    off = SolverOptions(acceptable_iter=0)
    assert int(stop_status(F, T, z, it, off, 10**6)) == Status.RUNNING
    with pytest.raises(ValueError, match="acceptable_iter"):
        SolverOptions(acceptable_iter=-1)


def test_the_barrier_floor_carries_the_complementarity_tolerance_into_the_scaling():
    # with the objective scaled by 4e-7 (HS99) the unscaled complementarity
    # compl / obj_scale <= compl_inf_tol needs mu below 4e-11
    assert barrier_floor(OPT, 1.0) == barrier_floor(OPT)
    assert float(barrier_floor(OPT, jnp.asarray(4e-7))) == pytest.approx(4e-7 * 1e-4 / 10)
    # scaled down only moderately, the floor is tol / 10 as without scaling
    assert float(barrier_floor(OPT, jnp.asarray(0.5))) == pytest.approx(OPT.tol / 10)
