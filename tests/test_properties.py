"""Property-based tests (hypothesis) at the API boundary.

Invalid input anywhere in its range gives the documented `ValueError` naming
the field; valid input never gives a `converged` result that holds a NaN or
violates its constraints beyond the tolerance.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import jaxbiped
from jaxbiped import model
from jaxbiped.gait import GaitSpec
from jaxbiped.nlp import SolverOptions, minimize

# Any float, the edge cases (0, -0, nan, +-inf, subnormals) included.
ANY_FLOAT = st.floats(allow_nan=True, allow_infinity=True)


def _positive(v):
    return v is not None and math.isfinite(v) and v > 0


def _nonnegative(v):
    return v is not None and math.isfinite(v) and v >= 0


# GaitSpec's documented domain, field by field (its docstring): a predicate and
# a strategy that draws inside and outside it.
SPEC_FIELDS = {
    "duration": (_positive, st.one_of(st.floats(0.2, 2.0), ANY_FLOAT)),
    "stride": (_positive, st.one_of(st.floats(0.1, 1.5), ANY_FLOAT)),
    "eps2": (_positive, st.one_of(st.floats(1e-4, 1.0), ANY_FLOAT)),
    "torque_scale": (_positive, st.one_of(st.floats(0.1, 10.0), ANY_FLOAT)),
    "clearance": (_nonnegative, st.one_of(st.floats(0.0, 0.1), ANY_FLOAT)),
    "friction": (
        lambda v: v is None or _positive(v),
        st.one_of(st.none(), st.floats(0.1, 2.0), ANY_FLOAT),
    ),
    "torque_bound": (
        lambda v: v is None or _positive(v),
        st.one_of(st.none(), st.floats(10.0, 500.0), ANY_FLOAT),
    ),
    "torque_rate_weight": (
        lambda v: v is None or _nonnegative(v),
        st.one_of(st.none(), st.floats(0.0, 1.0), ANY_FLOAT),
    ),
}


@settings(max_examples=300, deadline=None)
@given(st.fixed_dictionaries({k: s for k, (_, s) in SPEC_FIELDS.items()}))
def test_gait_spec_accepts_its_domain_and_names_the_field_outside_it(values):
    bad = [k for k, v in values.items() if not SPEC_FIELDS[k][0](v)]
    if not bad:
        spec = GaitSpec(**values)
        assert all(np.isfinite(v) for v in spec.options_summary().values() if _is_number(v))
        return
    with pytest.raises(ValueError) as err:
        GaitSpec(**values)
    assert any(f"GaitSpec.{k}" in str(err.value) for k in bad), (bad, str(err.value))


@settings(max_examples=400, deadline=None)
@given(st.sampled_from(sorted(SPEC_FIELDS)), ANY_FLOAT)
def test_gait_spec_field_alone(name, value):
    """One field at a time, the others at their defaults: every float outside the
    field's domain (NaN and +-inf among them) is refused naming that field."""
    if SPEC_FIELDS[name][0](value):
        assert getattr(GaitSpec(**{name: value}), name) == value
        return
    with pytest.raises(ValueError, match=f"GaitSpec.{name}"):
        GaitSpec(**{name: value})


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


@settings(max_examples=200, deadline=None)
@given(
    st.integers(-5, 200),
    st.integers(-5, 200),
)
def test_gait_spec_grid(knots, exempt):
    if knots >= 10 and 0 <= exempt < knots // 2:
        assert GaitSpec(knots=knots, exempt=exempt).knots == knots
        return
    with pytest.raises(ValueError, match="GaitSpec.(knots|exempt)"):
        GaitSpec(knots=knots, exempt=exempt)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.one_of(st.floats(0.5, 80.0), ANY_FLOAT), min_size=5, max_size=5))
def test_masses_outside_their_domain_are_refused(masses):
    # positive, and not so small that the inertia m L^2 / 12 underflows to 0 (XLA on
    # a CPU flushes subnormals to zero)
    inertia = np.asarray(jnp.asarray(masses) * jnp.asarray(model.PAPER_LENGTHS) ** 2 / 12.0)
    if all(_positive(m) for m in masses) and np.all(inertia > 0):
        p = model.from_masses(masses)
        assert np.all(np.isfinite(np.asarray(p.inertia)))
        return
    with pytest.raises(ValueError, match="BipedParams.masses"):
        model.from_masses(masses)


@settings(max_examples=100, deadline=None)
@given(st.sampled_from(["tol", "feas_tol", "compl_inf_tol", "mu_init"]), ANY_FLOAT)
def test_solver_options_refuse_tolerances_outside_their_domain(name, value):
    if _positive(value):
        assert getattr(SolverOptions(**{name: value}), name) == value
        return
    with pytest.raises(ValueError, match=f"SolverOptions.{name}"):
        SolverOptions(**{name: value})


# Random convex QPs with a known feasible point: min 1/2 x'Qx + c'x s.t.
# A x = A x_f, lo <= x <= hi, with x_f inside the bounds. Shapes are fixed and
# the data are arguments, so every example runs the one compiled solve.
N_QP, M_QP = 6, 2


def _qp(x, q, c, a, b):
    return 0.5 * x @ q @ x + c @ x


def _qp_eq(x, q, c, a, b):
    return a @ x - b


@jax.jit
def _solve_qp(q, c, a, b, lo, hi, x0):
    return minimize(_qp, x0, eq=_qp_eq, lower=lo, upper=hi, args=(q, c, a, b))


@st.composite
def convex_qps(draw):
    seed = draw(st.integers(0, 2**31 - 1))
    scale = draw(st.sampled_from([1e-3, 1.0, 1e3]))
    r = np.random.default_rng(seed)
    g = r.standard_normal((N_QP, N_QP))
    q = scale * (g @ g.T / N_QP + draw(st.sampled_from([0.0, 1e-6, 1.0])) * np.eye(N_QP))
    c = scale * r.standard_normal(N_QP) * draw(st.sampled_from([1.0, 100.0]))
    a = r.standard_normal((M_QP, N_QP))
    lo = -r.uniform(0.1, 3.0, N_QP)
    hi = r.uniform(0.1, 3.0, N_QP)
    x_f = lo + r.uniform(0.05, 0.95, N_QP) * (hi - lo)
    x0 = r.uniform(-5.0, 5.0, N_QP)  # outside the bounds too: the solver pushes it in
    return q, c, a, a @ x_f, lo, hi, x0, x_f


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(convex_qps())
def test_minimize_never_reports_a_false_success(data):
    q, c, a, b, lo, hi, x0, x_f = data
    res = _solve_qp(*(jnp.asarray(v) for v in (q, c, a, b, lo, hi, x0)))
    if not bool(res.converged):
        return
    x = np.asarray(res.x)
    assert np.all(np.isfinite(x)) and np.isfinite(float(res.fun))
    opts = SolverOptions()
    assert float(res.max_violation) <= opts.feas_tol
    assert np.all(x >= lo - opts.feas_tol) and np.all(x <= hi + opts.feas_tol)
    assert np.max(np.abs(a @ x - b)) <= opts.feas_tol
    # convex: the optimum is global, so no worse than the known feasible point
    f_opt, f_feas = _qp(x, q, c, a, b), _qp(x_f, q, c, a, b)
    assert f_opt <= f_feas + 1e-6 * (1.0 + abs(f_feas))


SPEC12 = GaitSpec(knots=12, exempt=1)


# derandomized: each example is a solve of seconds, so CI runs the same few
@settings(
    max_examples=4, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(
    st.lists(st.floats(1.0, 20.0), min_size=4, max_size=4),
    st.floats(10.0, 80.0),
    st.floats(0.4, 0.9),
    st.floats(0.3, 0.8),
)
def test_a_converged_gait_is_finite_and_feasible(legs, torso, duration, stride):
    """Random masses and step (duration and stride are traced: one compiled solve)."""
    spec = GaitSpec(knots=12, exempt=1, duration=duration, stride=stride)
    sol = jaxbiped.optimize(model.from_masses([*legs, torso]), spec)
    if not sol.converged:
        assert sol.status != "converged"
        return
    for arr in (sol.q, sol.dq, sol.u):
        assert np.all(np.isfinite(np.asarray(arr)))
    assert np.isfinite(sol.cot)
    assert sol.report.max_violation <= 1e-8
