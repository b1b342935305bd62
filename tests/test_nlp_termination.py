"""Optimality measures and termination tests (jaxbiped.nlp.ipm.termination)."""

import types

import jax.numpy as jnp
import pytest

from jaxbiped.nlp import SolverOptions, Status
from jaxbiped.nlp._minimize import _Spec
from jaxbiped.nlp.ipm.problem import make_problem
from jaxbiped.nlp.ipm.termination import converged, optimality_measures, stop_status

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
