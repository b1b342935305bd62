"""Entry into and exit from the restoration phase (jaxbiped.nlp.ipm.restoration)."""

import dataclasses
import types

import jax.numpy as jnp
import pytest

from jaxbiped.nlp import SolverOptions, Status
from jaxbiped.nlp._minimize import _Spec
from jaxbiped.nlp.ipm.initialisation import initial_state
from jaxbiped.nlp.ipm.problem import make_problem
from jaxbiped.nlp.ipm.restoration import (
    KAPPA_RESTO,
    enter_restoration,
    restoration_update,
)

OPT = SolverOptions()


def _setup(c0=1.0):
    """x in [0, 10] with one equality row; the state as restoration entered
    it at theta = c0."""
    spec = _Spec(lambda x: x[0], lambda x: x[:1] - 1.0, None, 1, 1, 0)
    p = make_problem(spec, (), jnp.asarray([0.0]), jnp.asarray([10.0]), OPT.feas_tol)
    _, st = initial_state(p, OPT, jnp.asarray([2.0]), None, None, None)
    st = dataclasses.replace(st, c=jnp.asarray([c0]), f=jnp.asarray(2.0))
    st = enter_restoration(
        st,
        jnp.asarray(c0),
        jnp.asarray(5.0),
        jnp.asarray(0.1),
        jnp.asarray(0.5),
        jnp.zeros(1),
        jnp.asarray(0.0),
        jnp.asarray(True),
    )
    return p, st


def _search(z, c, accepted=True):
    return types.SimpleNamespace(
        full_accepted=jnp.asarray(accepted),
        backtrack_accepted=jnp.asarray(False),
        alpha=jnp.asarray(1.0),
        trial_z=jnp.asarray(z),
        trial_f=jnp.asarray(z[0]),
        trial_c=jnp.asarray(c),
        dx=jnp.zeros(1),
    )


def test_entry_records_the_point_in_the_filter():
    _, st = _setup()
    assert bool(st.in_restoration) and float(st.restoration_theta0) == 1.0
    assert bool(st.filter.contains(1.0, 5.0)) and int(st.filter.count) == 1
    assert int(st.status) == Status.RUNNING


def test_entry_after_non_finite_trials_is_nonfinite():
    _, st = _setup()
    st = enter_restoration(
        st,
        jnp.asarray(1.0),
        jnp.asarray(5.0),
        jnp.asarray(0.1),
        jnp.asarray(0.5),
        jnp.zeros(1),
        jnp.asarray(0.0),
        jnp.asarray(False),
    )
    assert int(st.status) == Status.NONFINITE


@pytest.mark.parametrize(
    "theta_new, leaves", [(0.5 * KAPPA_RESTO, True), (1.01 * KAPPA_RESTO, False)]
)
def test_exit_needs_a_reduction_of_theta(theta_new, leaves):
    p, st = _setup()
    ctx = types.SimpleNamespace(theta=jnp.asarray(1.0))
    new = restoration_update(
        p, OPT, st, _search([1.5], [theta_new]), ctx, jnp.asarray(0.1), jnp.asarray(0.0)
    )
    assert bool(new.in_restoration) != leaves
    assert bool(new.estimate_y) == leaves  # y is re-estimated on exit
    if leaves:  # bound multipliers reset to mu / distance
        assert float(new.z_lower[0]) == pytest.approx(0.1 / 1.5)
        assert float(new.z_upper[0]) == pytest.approx(0.1 / 8.5)
    assert int(new.status) == Status.RUNNING


def test_stall_at_positive_violation_is_infeasible():
    p, st = _setup()
    st = dataclasses.replace(st, stall_count=jnp.asarray(4), mu_restoration=jnp.asarray(1e-12))
    ctx = types.SimpleNamespace(theta=jnp.asarray(1.0))
    new = restoration_update(
        p, OPT, st, _search([1.5], [1.0]), ctx, jnp.asarray(0.1), jnp.asarray(0.0)
    )
    assert int(new.stall_count) == 5 and int(new.status) == Status.INFEASIBLE
    # the same stall while mu_r is above its floor is not yet a verdict
    st = dataclasses.replace(st, mu_restoration=jnp.asarray(1e-6))
    new = restoration_update(
        p, OPT, st, _search([1.5], [1.0]), ctx, jnp.asarray(0.1), jnp.asarray(0.0)
    )
    assert int(new.status) == Status.RUNNING


def test_iteration_limit_of_the_phase():
    p, st = _setup()
    st = dataclasses.replace(st, restoration_iter=jnp.asarray(OPT.max_resto_iter - 1))
    ctx = types.SimpleNamespace(theta=jnp.asarray(1.0))
    new = restoration_update(
        p, OPT, st, _search([1.5], [0.99]), ctx, jnp.asarray(0.1), jnp.asarray(0.0)
    )
    assert int(new.status) == Status.RESTORATION_FAILED
