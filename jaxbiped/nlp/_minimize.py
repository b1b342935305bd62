"""Public entry point `minimize` (argument checking + jit)."""

from __future__ import annotations

import dataclasses
import functools
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax

from . import ipm
from ._options import SolverOptions
from ._results import Result
from .implicit import implicit_layer


@dataclasses.dataclass(frozen=True)
class _Spec:
    """Static problem description (hashable: functions compare by identity).

    Either ``eq`` / ``ineq`` or ``both`` (one function returning the pair) is
    set; the solver reads the constraints only through `constraints`."""

    fun: Callable
    eq: Callable | None
    ineq: Callable | None
    n: int
    m_eq: int
    m_in: int
    both: Callable | None = None

    def constraints(self, x, *args):
        """``(eq(x), ineq(x))`` as flat float64 arrays ``(m_eq,)``, ``(m_in,)``."""
        dt = jnp.float64
        if self.both is not None:
            e, i = self.both(x, *args)
            return jnp.ravel(e).astype(dt), jnp.ravel(i).astype(dt)
        e = jnp.ravel(self.eq(x, *args)).astype(dt) if self.m_eq else jnp.zeros(0, dt)
        i = jnp.ravel(self.ineq(x, *args)).astype(dt) if self.m_in else jnp.zeros(0, dt)
        return e, i


def _concrete(a):
    return not isinstance(a, jax.core.Tracer)


def _check_vector(name, a, n):
    if a is None:
        return None
    arr = jnp.asarray(a, dtype=jnp.float64) if _concrete(a) else jnp.asarray(a)
    if arr.ndim == 0:
        arr = jnp.broadcast_to(arr, (n,))
    if arr.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},) like x0, got {arr.shape}")
    if _concrete(arr) and np.any(np.isnan(np.asarray(arr))):
        raise ValueError(f"{name} contains NaN")
    return arr.astype(jnp.float64)


def _vector_size(what, shp):
    """Size of a scalar or 1-D output ``shp`` (a ShapeDtypeStruct) of ``what``."""
    if not hasattr(shp, "shape") or len(shp.shape) > 1:
        raise ValueError(f"{what} must return a scalar or 1-D array, got {shp}")
    return int(np.prod(shp.shape))


def _out_size(name, f, x0, args):
    if f is None:
        return 0
    if not callable(f):
        raise ValueError(f"{name} must be callable or None")
    return _vector_size(f"{name}(x, *args)", jax.eval_shape(lambda x, a: f(x, *a), x0, args))


def _pair_sizes(f, x0, args):
    if not callable(f):
        raise ValueError("constraints must be callable or None")
    shp = jax.eval_shape(lambda x, a: f(x, *a), x0, args)
    if not (isinstance(shp, (tuple, list)) and len(shp) == 2):
        raise ValueError("constraints(x, *args) must return a pair (eq values, ineq values)")
    return tuple(
        _vector_size(f"constraints(x, *args)[{name!r}]", s)
        for name, s in zip(("eq", "ineq"), shp, strict=False)
    )


def minimize(
    fun,
    x0,
    *,
    eq=None,
    ineq=None,
    lower=None,
    upper=None,
    args=(),
    options=None,
    init_multipliers=None,
    mu_init=None,
    bound_push=None,
    constraints=None,
    x_scale=None,
) -> Result:
    """Minimise ``fun(x, *args)`` s.t. ``eq(x, *args) == 0``,
    ``ineq(x, *args) >= 0`` and ``lower <= x <= upper``.

    Args:
      fun: scalar objective.  eq, ineq: vector constraint functions or None.
      constraints: instead of ``eq`` and ``ineq``, one function returning the
        pair ``(eq(x, *args), ineq(x, *args))`` (either may be empty).  Use it
        when the two share work (as the rows of a collocation problem share the
        dynamics): the solver then evaluates and differentiates that work once,
        not twice.
      x0: start point, 1-D float array of shape ``(n,)``.
      lower, upper: bounds, shape ``(n,)`` or scalar; +-inf allowed.
      args: tuple of arrays passed to all functions; ``res.x``, ``res.fun``
        and ``res.multipliers`` are differentiable w.r.t. ``args`` (and the
        bounds) by implicit differentiation of the active-set KKT system.
      options: `SolverOptions`.
      init_multipliers: `Multipliers` of a previous solve (warm start;
        combine with a small ``mu_init``).
      mu_init, bound_push: initial barrier parameter and the relative push of
        ``x0`` into the interior, as (traceable) scalars overriding
        ``options.mu_init`` and ``options.bound_push`` /
        ``options.warm_start_bound_push``: unlike options they do not
        recompile, so a continuation can run every stage in one program.
      x_scale: positive scales of the variables, shape ``(n,)`` or scalar
        (traced: a new value does not recompile). The solver then works in
        ``y = x / x_scale`` (IPOPT's user variable scaling): steps, bound
        pushes and the Hessian's regularisation act on ``y``. ``x``, ``fun``
        and the multipliers are returned for ``x`` as always;
        ``kkt_residual``, ``dual_infeasibility`` and the bound part of
        ``max_violation`` refer to ``y``.

    Returns:
      `Result`.  Works under ``jit``/``vmap``/``grad``.  Derivatives
      are those of the KKT point reached; they are meaningful only where
      ``res.converged`` (and strict complementarity) holds.  The compiled
      solver is cached per (function objects, shapes, options): define
      ``fun``/``eq``/``ineq`` once rather than as fresh lambdas per call.
    """
    options = SolverOptions() if options is None else options
    if not isinstance(options, SolverOptions):
        raise ValueError("options must be a SolverOptions instance")
    if not callable(fun):
        raise ValueError("fun must be callable")
    if not isinstance(args, tuple):
        raise ValueError("args must be a tuple")
    x0a = jnp.asarray(x0)
    if x0a.ndim != 1 or x0a.shape[0] < 1:
        raise ValueError(f"x0 must be a non-empty 1-D array, got shape {x0a.shape}")
    if not jnp.issubdtype(x0a.dtype, jnp.floating):
        x0a = x0a.astype(jnp.float64)
    x0a = x0a.astype(jnp.float64)
    if _concrete(x0a) and not np.all(np.isfinite(np.asarray(x0a))):
        raise ValueError("x0 must be finite")
    n = x0a.shape[0]
    lo = _check_vector("lower", lower, n)
    up = _check_vector("upper", upper, n)
    lo = jnp.full(n, -jnp.inf) if lo is None else lo
    up = jnp.full(n, jnp.inf) if up is None else up
    if _concrete(lo) and _concrete(up) and np.any(np.asarray(lo) > np.asarray(up)):
        raise ValueError("lower must be <= upper elementwise")
    fshape = jax.eval_shape(lambda x, a: fun(x, *a), x0a, args)
    if getattr(fshape, "shape", None) not in ((), (1,)):
        raise ValueError(f"fun(x, *args) must return a scalar, got {fshape}")
    if constraints is not None:
        if eq is not None or ineq is not None:
            raise ValueError("give either constraints or eq/ineq, not both")
        me, mi = _pair_sizes(constraints, x0a, args)
    else:
        me = _out_size("eq", eq, x0a, args)
        mi = _out_size("ineq", ineq, x0a, args)
    if init_multipliers is not None:
        want = {"eq": (me,), "ineq": (mi,), "lower": (n,), "upper": (n,)}
        for k, shp in want.items():
            got = jnp.shape(getattr(init_multipliers, k))
            if got != shp:
                raise ValueError(f"init_multipliers.{k} must have shape {shp}, got {got}")
        init_multipliers = jax.tree_util.tree_map(
            lambda a: jnp.asarray(a, jnp.float64), init_multipliers
        )
    for name, v in (("mu_init", mu_init), ("bound_push", bound_push)):
        if v is None:
            continue
        if jnp.shape(v) != ():
            raise ValueError(f"{name} must be a scalar, got shape {jnp.shape(v)}")
        if _concrete(v) and not float(v) > 0:
            raise ValueError(f"{name} must be > 0, got {float(v)}")
    if constraints is not None:
        spec = _Spec(fun, None, None, n, me, mi, both=constraints)
    else:
        spec = _Spec(fun, eq if me else None, ineq if mi else None, n, me, mi)
    if x_scale is None:
        return _minimize_jit(
            spec, options, x0a, lo, up, init_multipliers, args, mu_init, bound_push
        )
    xs = _check_vector("x_scale", x_scale, n)
    if _concrete(xs) and not np.all(np.isfinite(np.asarray(xs)) & (np.asarray(xs) > 0)):
        raise ValueError("x_scale must be finite and > 0")
    # the solver sees y = x / xs; d/dy = xs d/dx, so bound multipliers scale with xs
    init_y = (
        None
        if init_multipliers is None
        else dataclasses.replace(
            init_multipliers, lower=init_multipliers.lower * xs, upper=init_multipliers.upper * xs
        )
    )
    res = _minimize_jit(
        _scaled_spec(spec),
        options,
        x0a / xs,
        lo / xs,
        up / xs,
        init_y,
        (xs,) + args,
        mu_init,
        bound_push,
    )
    m = res.multipliers
    return dataclasses.replace(
        res,
        x=xs * res.x,
        multipliers=dataclasses.replace(m, lower=m.lower / xs, upper=m.upper / xs),
    )


@functools.lru_cache(maxsize=64)
def _scaled_spec(spec: _Spec) -> _Spec:
    """`spec` in y = x / xs, with xs passed as the first of the args; cached, so
    that the compiled solver is reused (its functions compare by identity)."""

    def in_y(f):
        return None if f is None else (lambda y, xs, *a: f(xs * y, *a))

    return _Spec(
        in_y(spec.fun),
        in_y(spec.eq),
        in_y(spec.ineq),
        spec.n,
        spec.m_eq,
        spec.m_in,
        both=in_y(spec.both),
    )


@functools.partial(jax.jit, static_argnums=(0, 1))
def _minimize_jit(spec, options, x0, lower, upper, init, args, mu_init=None, bound_push=None):
    sg = lax.stop_gradient
    res = ipm.solve(
        spec,
        options,
        sg(x0),
        sg(lower),
        sg(upper),
        jax.tree_util.tree_map(sg, init),
        jax.tree_util.tree_map(sg, args),
        mu_init=None if mu_init is None else sg(mu_init),
        bound_push=None if bound_push is None else sg(bound_push),
    )
    x, f, mult = implicit_layer(
        spec, options, res.x, res.multipliers, sg(res.mu), args, lower, upper
    )
    return eqx.tree_at(lambda r: (r.x, r.fun, r.multipliers), res, (x, f, mult))
