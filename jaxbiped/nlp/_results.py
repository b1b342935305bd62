"""Result container and status codes of :func:`jaxbiped.nlp.minimize`."""

from __future__ import annotations

import equinox as eqx
import jax

# Status codes (int32 in ``Result.status``).  -1 only appears inside the loop.
#   converged            scaled KKT error <= tol and all unscaled tolerances met
#   max_iterations       iteration limit reached
#   infeasible           restoration stalled at a point of positive violation
#                        (local minimiser of infeasibility; see max_violation)
#   nonfinite            NaN/inf in f, c or their derivatives at an iterate,
#                        or every line-search trial point was non-finite
#   line_search_failed   feasible point where no trial step is acceptable
#   restoration_failed   restoration exceeded max_resto_iter
#   linear_solver_failed inertia correction exceeded delta_w_max
#   diverging            |x| > 1e20
RUNNING = -1
CONVERGED = 0
MAX_ITERATIONS = 1
INFEASIBLE = 2
NONFINITE = 3
LINE_SEARCH_FAILED = 4
RESTORATION_FAILED = 5
LINEAR_SOLVER_FAILED = 6
DIVERGING = 7

STATUS_NAMES = {
    RUNNING: "running",
    CONVERGED: "converged",
    MAX_ITERATIONS: "max_iterations",
    INFEASIBLE: "infeasible",
    NONFINITE: "nonfinite",
    LINE_SEARCH_FAILED: "line_search_failed",
    RESTORATION_FAILED: "restoration_failed",
    LINEAR_SOLVER_FAILED: "linear_solver_failed",
    DIVERGING: "diverging",
}


def status_name(status) -> str | list:
    """Readable name of a status code (nested list for a batch of codes)."""
    import numpy as np

    arr = np.asarray(status)
    if arr.ndim == 0:
        return STATUS_NAMES.get(int(arr), f"unknown({int(arr)})")
    return [status_name(a) for a in arr]


class Multipliers(eqx.Module):
    """Lagrange multipliers, sign convention of the stationarity condition

    ``grad f(x) + J_eq(x)^T eq - J_in(x)^T ineq - lower + upper = 0``

    with ``ineq >= 0``, ``lower >= 0``, ``upper >= 0`` (zero for infinite
    bounds).  Shapes: ``eq (m_eq,)``, ``ineq (m_in,)``, ``lower, upper (n,)``.
    """

    eq: jax.Array
    ineq: jax.Array
    lower: jax.Array
    upper: jax.Array


class Result(eqx.Module):
    """Outcome of a solve.  All leaves are arrays (batched under ``vmap``).

    Attributes:
      x: solution estimate, shape ``(n,)``.
      fun: objective at ``x`` (unscaled).
      converged: bool, True only if KKT tolerance and feasibility are met.
      status: int32 code; see :data:`STATUS_NAMES` / :attr:`status_name`.
      iterations: interior-point iterations taken (restoration included).
      max_violation: largest violation of ``eq``, ``ineq`` and bounds at
        ``x`` (absolute, unscaled); the local infeasibility measure when
        ``status == infeasible``.
      kkt_residual: IPOPT-style scaled optimality error ``E_0`` at ``x``.
      dual_infeasibility: unscaled ``||grad L||_inf`` at ``x``.
      mu: final barrier parameter.
      multipliers: :class:`Multipliers`.
    """

    x: jax.Array
    fun: jax.Array
    converged: jax.Array
    status: jax.Array
    iterations: jax.Array
    max_violation: jax.Array
    kkt_residual: jax.Array
    dual_infeasibility: jax.Array
    mu: jax.Array
    multipliers: Multipliers

    @property
    def status_name(self):
        return status_name(self.status)
