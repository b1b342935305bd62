"""Solver behaviour beyond the HS set: statuses, vmap, implicit gradients,
warm start, redundant constraints, input validation, verbose output."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxbiped  # noqa: F401  (float64)
from jaxbiped.nlp import STATUS_NAMES, SolverOptions, minimize, status_name


# ---------------------------------------------------------------- statuses
def test_infeasible_inequality_detected():
    # x0^2 + x1^2 <= -1 has no solution; local infeasibility measure is 1.
    res = minimize(
        lambda x: jnp.sum((x - 1.0) ** 2),
        jnp.array([0.5, 0.3]),
        ineq=lambda x: jnp.array([-1.0 - x[0] ** 2 - x[1] ** 2]),
    )
    assert res.status_name == "infeasible"
    assert not bool(res.converged)
    assert float(res.max_violation) == pytest.approx(1.0, abs=1e-4)


def test_infeasible_equalities_detected():
    res = minimize(
        lambda x: jnp.sum(x**2),
        jnp.array([0.5, 0.3]),
        eq=lambda x: jnp.array([x[0] - 1.0, x[0] - 2.0]),
    )
    assert res.status_name == "infeasible"
    assert float(res.max_violation) == pytest.approx(0.5, abs=1e-4)


def test_nan_at_start_is_nonfinite():
    res = minimize(lambda x: jnp.sum(x**2) + jnp.log(x[0] - 10.0), jnp.array([0.5, 0.3]))
    assert res.status_name == "nonfinite"
    assert not bool(res.converged)


def test_nan_during_iterations_is_nonfinite():
    # Minimiser of (x-3)^2 lies where the function is NaN (x > 2): the line
    # search only meets NaNs near x = 2 and must report it, not "converge".
    res = minimize(lambda x: (x[0] - 3.0) ** 2 + 0.0 * jnp.sqrt(2.0 - x[0]), jnp.array([0.0]))
    assert res.status_name == "nonfinite"
    assert not bool(res.converged)


def test_max_iterations():
    rosen = lambda x: 100.0 * (x[1] - x[0] ** 2) ** 2 + (1 - x[0]) ** 2
    res = minimize(rosen, jnp.array([-1.2, 1.0]), options=SolverOptions(max_iter=3))
    assert res.status_name == "max_iterations" and int(res.iterations) == 3
    assert not bool(res.converged)


def test_status_names():
    assert status_name(0) == "converged"
    assert status_name(np.array([0, 2, 3])) == ["converged", "infeasible", "nonfinite"]
    assert {"converged", "max_iterations", "infeasible", "nonfinite", "line_search_failed"} <= set(
        STATUS_NAMES.values()
    )


def test_vmap_mixed_statuses():
    def solve(p):
        return minimize(
            lambda x, p: jnp.sum((x - 2.0) ** 2),
            jnp.array([0.1, 0.2]),
            ineq=lambda x, p: jnp.array([p - x[0] ** 2 - x[1] ** 2]),
            args=(p,),
        )

    ps = jnp.array([1.0, -1.0, 4.0])
    res = jax.vmap(solve)(ps)
    assert res.status_name == ["converged", "infeasible", "converged"]
    np.testing.assert_allclose(res.x[0], [2**-0.5] * 2, atol=1e-7)
    np.testing.assert_allclose(res.x[2], [2**0.5] * 2, atol=1e-7)
    # Each batch member equals its own unbatched solve, though members finish
    # at different iterations (finished ones idle under vmap).
    for i, p in enumerate(ps):
        single = solve(p)
        assert int(single.iterations) == int(res.iterations[i])
        assert int(single.status) == int(res.status[i])
        np.testing.assert_allclose(single.x, res.x[i], atol=1e-12)


def test_any_cond_runs_the_branch_only_when_a_member_needs_it():
    from jaxbiped.nlp._batching import any_cond

    calls = []

    def expensive(x, y):
        jax.debug.callback(lambda: calls.append(1))
        return jnp.sin(x) * y

    def f(p, x, y):
        return any_cond(p, expensive, lambda x, y: -x, x, y)

    x = jnp.arange(3.0)
    batched = jax.jit(jax.vmap(f, in_axes=(0, 0, None)))
    for p in ([True, False, True], [False, True, False]):
        out = batched(jnp.array(p), x, 2.0)
        np.testing.assert_allclose(
            out, [f(pi, xi, 2.0) for pi, xi in zip(p, x, strict=False)], atol=0
        )
        np.testing.assert_allclose(out, np.where(p, np.sin(x) * 2.0, -x), atol=1e-15)
    calls.clear()
    out = batched(jnp.array([False, False, False]), x, 2.0)
    jax.effects_barrier()
    np.testing.assert_allclose(out, -x)
    assert calls == []  # a plain lax.cond under vmap would have run it

    # A pure branch, like the solver's: XLA may move pure code, and before
    # any_cond's optimization barrier it hoisted such a branch out of the
    # loop under vmap, so it ran on every call (the debug callback above is
    # a side effect, which XLA never moves, so it could not show that)
    pure_calls = []

    def host_sin(a):
        pure_calls.append(1)
        return np.sin(a)

    def pure_expensive(x, y):
        spec = jax.ShapeDtypeStruct(x.shape, x.dtype)
        return jax.pure_callback(host_sin, spec, x, vmap_method="broadcast_all") * y

    pure = jax.jit(
        jax.vmap(
            lambda p, x, y: any_cond(p, pure_expensive, lambda x, y: -x, x, y), in_axes=(0, 0, None)
        )
    )
    np.testing.assert_allclose(pure(jnp.array([False, False, False]), x, 2.0), -x)
    assert pure_calls == []
    np.testing.assert_allclose(
        pure(jnp.array([False, True, False]), x, 2.0),
        np.where([False, True, False], np.sin(x) * 2.0, -x),
        atol=1e-15,
    )
    assert pure_calls == [1]
    # an unbatched predicate with batched operands, and vmap of vmap
    np.testing.assert_allclose(
        jax.vmap(f, in_axes=(None, 0, None))(True, x, 2.0), np.sin(x) * 2.0, atol=1e-15
    )
    pp = jnp.array([[True, False, False], [False, False, True]])
    out = jax.vmap(jax.vmap(f, in_axes=(0, 0, None)), in_axes=(0, None, None))(pp, x, 2.0)
    np.testing.assert_allclose(out, np.where(pp, np.sin(x) * 2.0, -x), atol=1e-15)


# ------------------------------------------------------ degenerate problems
def test_duplicated_equality_constraint():
    eq = lambda x: jnp.array([x[0] + x[1] - 1.0, x[0] + x[1] - 1.0, 2 * x[0] + 2 * x[1] - 2.0])
    res = minimize(lambda x: jnp.sum(x**2) + x[2] ** 4, jnp.array([0.5, 0.3, 2.0]), eq=eq)
    assert res.status_name == "converged"
    np.testing.assert_allclose(res.x, [0.5, 0.5, 0.0], atol=1e-6)
    # Stationarity with the reported (non-unique) multipliers.
    g = jax.grad(lambda x: jnp.sum(x**2) + x[2] ** 4)(res.x)
    r = g + jax.jacobian(eq)(res.x).T @ res.multipliers.eq
    assert np.max(np.abs(r)) < 1e-7


def test_fixed_variable():
    res = minimize(
        lambda x: jnp.sum((x - 3.0) ** 2),
        jnp.array([0.0, 0.0]),
        lower=jnp.array([1.0, -jnp.inf]),
        upper=jnp.array([1.0, jnp.inf]),
    )
    assert res.status_name == "converged"
    np.testing.assert_allclose(res.x, [1.0, 3.0], atol=1e-7)


def test_objective_scaled_at_the_start_point_as_given():
    """IPOPT takes the objective's scaling factor from the gradient at x0 as the
    user gave it, before x0 is pushed into the bounds. Hock & Schittkowski
    (1981) problem 16 starts outside its bounds, at (-2, 1), where the
    gradient is 2406 and the factor 100/2406; at the pushed point (-0.49, 1)
    it would be 100/152. With IPOPT's factor the path is IPOPT's (19
    iterations in `benchmarks/nlp_vs_ipopt.py`) and ends at the published
    optimum f* = 0.25, x* = (0.5, 0.25). With the other it ends at the local
    minimum f = 23.14 at (-0.5, 0.707)."""
    rosen = lambda x: 100.0 * (x[1] - x[0] ** 2) ** 2 + (1.0 - x[0]) ** 2
    res = minimize(
        rosen,
        jnp.array([-2.0, 1.0]),
        ineq=lambda x: jnp.stack([x[0] + x[1] ** 2, x[0] ** 2 + x[1]]),
        lower=jnp.array([-0.5, -jnp.inf]),
        upper=jnp.array([0.5, 1.0]),
    )
    assert res.status_name == "converged"
    np.testing.assert_allclose(res.fun, 0.25, rtol=1e-6)
    np.testing.assert_allclose(res.x, [0.5, 0.25], atol=1e-6)


def test_solver_parts_name_operations_and_nothing_else():
    """`part` puts a name on the operations of the solver's parts (for
    profiles and `benchmarks/compile_anatomy.py`) without changing them."""
    from jaxbiped.nlp._scope import PARTS, part

    f = lambda x: jnp.sin(x) * 2.0
    x = jnp.linspace(0.0, 1.0, 5)
    g = part("gradient")(f)
    assert "/gradient/sin" in jax.jit(g).lower(x).as_text(debug_info=True)
    assert np.array_equal(jax.jit(f)(x), jax.jit(g)(x))
    text = (
        jax.jit(lambda z: minimize(_maratos_f, z, eq=_maratos_eq).x)
        .lower(jnp.array([0.5, 0.5]))
        .as_text(debug_info=True)
    )
    for name in ("iterate", "hessian", "kkt_factor", "line_search", "trial_point"):
        assert f"/{name}/" in text, name
    with pytest.raises(ValueError, match="part name must be one of"):
        part("no_such_part")
    assert "gmres" in PARTS


def _maratos_f(x):
    return 2.0 * (x[0] ** 2 + x[1] ** 2 - 1.0) - x[0]


def _maratos_eq(x):
    return jnp.array([x[0] ** 2 + x[1] ** 2 - 1.0])


def test_second_order_corrections_on_the_maratos_example():
    """min 2(x1^2 + x2^2 - 1) - x1 on the unit circle, optimum (1, 0), f = -1
    (Maratos's example, Nocedal & Wright, Numerical Optimization, 2nd ed.,
    example 15.4): full Newton steps raise the infeasibility, so without
    corrections the filter cuts them. From far round the circle the
    corrections save iterations: 20 without, 16 with one, 15 with up to four
    (this code, 2026-12-20)."""
    x0 = jnp.array([np.cos(3.0), np.sin(3.0)])
    its = {}
    for soc in (0, 1, 4):
        r = minimize(_maratos_f, x0, eq=_maratos_eq, options=SolverOptions(max_soc=soc))
        assert r.converged, (soc, status_name(r.status))
        np.testing.assert_allclose(r.x, [1.0, 0.0], atol=1e-7)
        its[soc] = int(r.iterations)
    assert its[1] < its[0] and its[4] < its[0], its
    for bad in (-1, 1.5):
        with pytest.raises(ValueError, match="max_soc"):
            SolverOptions(max_soc=bad)


# ------------------------------------------------------------- warm start
# Module-level functions: the compiled solver is cached per function object,
# so repeated solves (finite differences, warm starts) do not recompile.
def _hs71_f(x, p):
    return x[0] * x[3] * (x[0] + x[1] + x[2]) + x[2]


def _hs71_eq(x, p):
    return jnp.array([jnp.sum(x**2) - p])


def _hs71_ineq(x, p):
    return jnp.array([jnp.prod(x) - 25.0])


def _hs71_param():
    return _hs71_f, dict(eq=_hs71_eq, ineq=_hs71_ineq, lower=jnp.ones(4), upper=5 * jnp.ones(4))


def test_warm_start_fewer_iterations():
    f, kw = _hs71_param()
    x0 = jnp.array([1.0, 5.0, 5.0, 1.0])
    r0 = minimize(f, x0, args=(40.0,), **kw)
    cold = minimize(f, x0, args=(40.5,), **kw)
    warm = minimize(
        f,
        r0.x,
        args=(40.5,),
        init_multipliers=r0.multipliers,
        options=SolverOptions(mu_init=1e-6),
        **kw,
    )
    assert cold.status_name == warm.status_name == "converged"
    assert int(warm.iterations) <= int(cold.iterations) // 2
    assert float(warm.fun) == pytest.approx(float(cold.fun), rel=1e-8)


# ------------------------------------------------- implicit differentiation
def _circle_f(x, p):
    return (x[0] - p[0]) ** 2 + (x[1] - p[1]) ** 2


def _circle_ineq(x, p):
    return jnp.array([1.0 - x[0] ** 2 - x[1] ** 2, x[0] + 3.0])


# Both sensitivity solves of nlp/implicit.py: the active-set pseudo-inverse
# and the barrier KKT system through the solver's KKT factorisation.
METHODS = ("pinv", "kkt")


def _circle_solution(p, method="pinv"):
    # min |x - p|^2  s.t. 1 - |x|^2 >= 0 (ineq), x0 + 3 >= 0 (never active),
    # x1 >= 0 (bound).
    return minimize(
        _circle_f,
        jnp.array([0.1, 0.2]),
        ineq=_circle_ineq,
        lower=jnp.array([-jnp.inf, 0.0]),
        args=(p,),
        options=SolverOptions(implicit_diff=method),
    )


def _circle_x_and_f(p, method="pinv"):
    r = _circle_solution(p, method)
    return jnp.concatenate([r.x, r.fun[None]])


def _fd_check(fun, p, h=1e-6, tol=1e-5):
    J = np.asarray(jax.jacobian(fun)(p))
    cols = [
        (np.asarray(fun(p + h * e)) - np.asarray(fun(p - h * e))) / (2 * h)
        for e in np.eye(p.shape[0])
    ]
    Jfd = np.stack(cols, axis=-1)
    np.testing.assert_allclose(J, Jfd, atol=tol, rtol=tol)
    return J


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize(
    "p, case",
    [
        (jnp.array([2.0, 1.0]), "active inequality"),
        (jnp.array([0.3, 0.2]), "slack inequality and bound"),
        (jnp.array([0.5, -0.5]), "active bound"),
        (jnp.array([2.0, -1.0]), "active inequality and bound"),
    ],
)
def test_implicit_gradients_vs_finite_differences(p, case, method):
    assert _circle_solution(p, method).status_name == "converged"
    J = _fd_check(lambda q: _circle_x_and_f(q, method), p)  # rows: dx0, dx1, dfun
    if case == "slack inequality and bound":
        # Interior solution x = p: dx/dp = I.  Treating the slack inequality
        # as active would give a rank-deficient (wrong) Jacobian.
        np.testing.assert_allclose(J[:2], np.eye(2), atol=1e-6)
    if case == "active inequality":
        # x = p/|p| on the circle: dx/dp = (I - x x^T)/|p|.
        x = np.asarray(p) / np.linalg.norm(p)
        np.testing.assert_allclose(
            J[:2], (np.eye(2) - np.outer(x, x)) / np.linalg.norm(p), atol=1e-6
        )


def _sq2(x):
    return jnp.sum((x - 2.0) ** 2)


@pytest.mark.parametrize("method", METHODS)
def test_grad_wrt_bounds_and_under_vmap(method):
    # min (x - 2)^2 with x <= u: x* = u, d x*/du = 1, d f*/du = 2 (u - 2).
    def sol(u):
        return minimize(
            _sq2,
            jnp.array([0.0]),
            upper=jnp.array([u]),
            options=SolverOptions(implicit_diff=method),
        )

    g = jax.vmap(jax.grad(lambda u: sol(u).fun))(jnp.array([1.0, 3.0]))
    np.testing.assert_allclose(g, [2 * (1.0 - 2.0), 0.0], atol=1e-6)
    dx = jax.grad(lambda u: sol(u).x[0])(1.0)
    assert float(dx) == pytest.approx(1.0, abs=1e-6)


@pytest.mark.parametrize("method", METHODS)
def test_multiplier_sensitivity_hs71(method):
    f, kw = _hs71_param()
    x0 = jnp.array([1.0, 5.0, 5.0, 1.0])
    opts = SolverOptions(implicit_diff=method)
    sol = lambda p: minimize(f, x0, args=(p,), options=opts, **kw)
    # Envelope theorem: d f*/d p = -y_eq (eq is sum(x^2) - p).
    g = jax.grad(lambda p: sol(p).fun)(40.0)
    assert float(g) == pytest.approx(-float(sol(40.0).multipliers.eq[0]), rel=1e-6)
    _fd_check(lambda p: sol(p[0]).x, jnp.array([40.0]), h=1e-5, tol=1e-4)


# ------------------------------------------------------- variable scaling
def test_variable_scaling_keeps_the_solution_and_its_derivatives():
    """x_scale changes the solver's coordinates, not the problem: HS071 ends
    at the same point with the same multipliers (returned for x), a warm
    start from them stays warm, and the implicit gradient is unchanged."""
    f, kw = _hs71_param()
    x0 = jnp.array([1.0, 5.0, 5.0, 1.0])
    xs = jnp.array([2.0, 10.0, 0.1, 3.0])  # x[0] = 1 sits on its lower bound
    plain = minimize(f, x0, args=(40.0,), **kw)
    scaled = minimize(f, x0, args=(40.0,), x_scale=xs, **kw)
    assert plain.status_name == scaled.status_name == "converged"
    np.testing.assert_allclose(scaled.x, plain.x, atol=1e-7)
    for name in ("eq", "ineq", "lower", "upper"):
        np.testing.assert_allclose(
            getattr(scaled.multipliers, name), getattr(plain.multipliers, name), atol=1e-6
        )
    # and on the way in: from the solution and its multipliers, the start is
    # dual feasible (1.09 when the bound multipliers are passed untransformed)
    start = minimize(
        f,
        scaled.x,
        args=(40.0,),
        x_scale=xs,
        init_multipliers=scaled.multipliers,
        options=SolverOptions(mu_init=1e-9, max_iter=0),
        **kw,
    )
    assert float(start.dual_infeasibility) < 1e-3, float(start.dual_infeasibility)
    # a warm re-solve at a neighbouring parameter converges in a few iterations
    warm = minimize(
        f,
        scaled.x,
        args=(40.5,),
        x_scale=xs,
        init_multipliers=scaled.multipliers,
        options=SolverOptions(mu_init=1e-6),
        **kw,
    )
    assert warm.status_name == "converged" and int(warm.iterations) <= 6, int(warm.iterations)
    g = jax.grad(lambda p: minimize(f, x0, args=(p,), x_scale=xs, **kw).fun)(40.0)
    assert float(g) == pytest.approx(-float(plain.multipliers.eq[0]), rel=1e-6)
    _fd_check(
        lambda p: minimize(f, x0, args=(p[0],), x_scale=xs, **kw).x,
        jnp.array([40.0]),
        h=1e-5,
        tol=1e-4,
    )


@pytest.mark.parametrize(
    "x_scale",
    [
        jnp.array([1.0, 0.0]),
        -1.0,
        jnp.array([1.0, jnp.nan]),
        jnp.ones(3),
        jnp.array([1.0, jnp.inf]),
    ],
)
def test_bad_variable_scaling_raises(x_scale):
    with pytest.raises(ValueError, match="x_scale"):
        minimize(lambda x: jnp.sum(x**2), jnp.ones(2), x_scale=x_scale)


# --------------------------------------------------------- input checking
@pytest.mark.parametrize(
    "kwargs, word",
    [
        (dict(x0=jnp.ones((2, 2))), "x0"),
        (dict(x0=jnp.array([1.0, jnp.nan])), "x0"),
        (dict(lower=jnp.zeros(3)), "lower"),
        (dict(upper=jnp.zeros(3)), "upper"),
        (dict(lower=jnp.array([1.0, 0.0]), upper=jnp.array([0.0, 1.0])), "lower"),
    ],
)
def test_bad_input_raises(kwargs, word):
    args = dict(x0=jnp.ones(2)) | kwargs
    x0 = args.pop("x0")
    with pytest.raises(ValueError, match=word):
        minimize(lambda x: jnp.sum(x**2), x0, **args)


def test_verbose_prints_iteration_table(capfd):
    minimize(
        lambda x: jnp.sum((x - 1.0) ** 2),
        jnp.array([0.0, 0.0]),
        lower=jnp.zeros(2),
        options=SolverOptions(verbose=True),
    )
    out = capfd.readouterr().out
    assert "inf_pr" in out and "inf_du" in out and "alpha_pr" in out
    assert len(out.strip().splitlines()) >= 3


def _dup_f(x, p):
    return (x[0] - p) ** 2 + x[1] ** 2


def _dup_eq(x, p):
    return jnp.array([x[0] + x[1] - 1.0, 2.0 * x[0] + 2.0 * x[1] - 2.0])


@pytest.mark.parametrize("method", METHODS)
def test_implicit_gradient_with_redundant_equalities(method):
    # x0 = (p + 1)/2, x1 = (1 - p)/2 despite the rank-deficient Jacobian.
    sol = lambda p: (
        minimize(
            _dup_f,
            jnp.array([0.0, 0.0]),
            eq=_dup_eq,
            args=(p,),
            options=SolverOptions(implicit_diff=method),
        ).x
    )
    J = jax.jacobian(sol)(0.3)
    np.testing.assert_allclose(J, [0.5, -0.5], atol=1e-7)


# ------------------------------------------------- constraints as one pair
def _hs71_pair(x, p):
    return _hs71_eq(x, p), _hs71_ineq(x, p)


@pytest.mark.parametrize("method", METHODS)
def test_constraint_pair_matches_separate_functions(method):
    # `constraints=` is the same problem as eq/ineq: same optimum, same
    # multipliers and the same implicit derivatives.
    f, kw = _hs71_param()
    x0 = jnp.array([1.0, 5.0, 5.0, 1.0])
    opts = SolverOptions(implicit_diff=method)
    bounds = dict(lower=kw["lower"], upper=kw["upper"])
    sep = lambda p: minimize(f, x0, args=(p,), options=opts, **kw)
    pair = lambda p: minimize(f, x0, constraints=_hs71_pair, args=(p,), options=opts, **bounds)
    a, b = sep(40.0), pair(40.0)
    assert a.status_name == b.status_name == "converged"
    np.testing.assert_allclose(b.x, a.x, rtol=1e-9)
    np.testing.assert_allclose(b.multipliers.eq, a.multipliers.eq, rtol=1e-7)
    np.testing.assert_allclose(b.multipliers.ineq, a.multipliers.ineq, rtol=1e-7)
    ga = jax.grad(lambda p: sep(p).x[0])(40.0)
    gb = jax.grad(lambda p: pair(p).x[0])(40.0)
    assert float(gb) == pytest.approx(float(ga), rel=1e-6)


def test_constraint_pair_with_empty_part_and_bad_input():
    f = lambda x: jnp.sum((x - 2.0) ** 2)
    only_eq = lambda x: (jnp.array([x[0] + x[1] - 1.0]), jnp.zeros(0))
    r = minimize(f, jnp.zeros(2), constraints=only_eq)
    assert r.status_name == "converged"
    np.testing.assert_allclose(r.x, [0.5, 0.5], atol=1e-7)
    with pytest.raises(ValueError, match="either constraints or eq/ineq"):
        minimize(f, jnp.zeros(2), constraints=only_eq, eq=lambda x: x[:1])
    with pytest.raises(ValueError, match="pair"):
        minimize(f, jnp.zeros(2), constraints=lambda x: x[:1])
    with pytest.raises(ValueError, match="ineq"):
        minimize(f, jnp.zeros(2), constraints=lambda x: (x[:1], jnp.ones((2, 2))))


# ---------------------------------------------------------------- history
def _rosenbrock(x):
    return (1 - x[0]) ** 2 + 100 * (x[1] - x[0] ** 2) ** 2


def _disc(x):
    return jnp.array([1.5 - x[0] ** 2 - x[1] ** 2])


def test_history_is_the_iteration_table_and_does_not_change_the_solve(capfd):
    x0 = jnp.array([-1.2, 1.0])
    plain = minimize(_rosenbrock, x0, ineq=_disc)
    res = minimize(_rosenbrock, x0, ineq=_disc, options=SolverOptions(verbose=True, history=64))
    printed = [
        line.split()
        for line in capfd.readouterr().out.splitlines()
        if line.strip() and line.split()[0].isdigit()
    ]
    h = res.history.to_dict()
    assert plain.history is None and bool(res.converged)
    np.testing.assert_array_equal(res.x, plain.x)
    # one row per iterate, the start included, as printed
    assert len(h["objective"]) == int(res.iterations) + 1 == len(printed)
    cols = {"objective": 2, "inf_pr": 3, "inf_du": 4, "step_norm": 6, "alpha_dual": 8}
    for name, col in cols.items():
        table = np.array([float(row[col]) for row in printed])
        np.testing.assert_allclose(h[name], table, rtol=1e-2, atol=1e-12, err_msg=name)
    np.testing.assert_allclose(np.log10(h["mu"]), [float(r[5]) for r in printed], atol=0.051)
    assert not h["restoration"].any()
    # the last row is the returned iterate
    assert h["objective"][-1] == pytest.approx(float(res.fun), rel=1e-12)
    assert h["inf_pr"][-1] == pytest.approx(float(res.max_violation), abs=1e-15)
    # a short buffer keeps the first rows, and the solve is the same
    short = minimize(_rosenbrock, x0, ineq=_disc, options=SolverOptions(history=5))
    np.testing.assert_array_equal(short.x, plain.x)
    assert int(np.sum(short.history.recorded)) == 5
    for name, v in short.history.to_dict().items():
        np.testing.assert_array_equal(v, h[name][:5], err_msg=name)


def test_history_flags_restoration_iterates():
    # infeasible: the solve ends in restoration, and the table says so
    res = minimize(
        lambda x: jnp.sum((x - 1.0) ** 2),
        jnp.array([0.5, 0.3]),
        ineq=lambda x: jnp.array([-1.0 - x[0] ** 2 - x[1] ** 2]),
        options=SolverOptions(history=500),
    )
    h = res.history.to_dict()
    assert res.status_name == "infeasible"
    assert h["restoration"].any() and not h["restoration"][0]


def test_history_under_vmap():
    """Each member records its own rows: as many as its iterations plus the
    start, the last one its own returned objective."""

    def solve(c, p):
        return minimize(
            lambda x: jnp.sum((x - c) ** 4) + p * x[0] ** 2,
            jnp.zeros(2),
            lower=jnp.zeros(2),
            options=SolverOptions(history=60),
        )

    batch = jax.vmap(solve)(jnp.array([1.0, -1.0, 3.0]), jnp.array([0.0, 1.0, 0.1]))
    its = np.asarray(batch.iterations)
    assert len(set(its.tolist())) > 1  # members that finish at different iterations
    for i in range(3):
        rec = np.asarray(batch.history.recorded[i])
        assert rec.sum() == its[i] + 1 and rec[: its[i] + 1].all()
        last = np.asarray(batch.history.objective[i])[its[i]]
        assert last == pytest.approx(float(batch.fun[i]), rel=1e-12)


@pytest.mark.parametrize("value", [-1, 2.5, True])
def test_history_option_checked(value):
    with pytest.raises(ValueError, match="history"):
        SolverOptions(history=value)
