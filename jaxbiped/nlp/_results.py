"""Result container and status codes of `jaxbiped.nlp.minimize`."""

from __future__ import annotations

import dataclasses
import enum

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np


class Status(enum.IntEnum):
    """Outcome of a solve, stored as its int32 code in ``Result.status``.

    ``RUNNING`` (-1) only appears inside the loop.  ``Status(code).message``
    says what the code means.
    """

    RUNNING = -1
    CONVERGED = 0
    MAX_ITERATIONS = 1
    INFEASIBLE = 2
    NONFINITE = 3
    LINE_SEARCH_FAILED = 4
    RESTORATION_FAILED = 5
    LINEAR_SOLVER_FAILED = 6
    DIVERGING = 7
    ACCEPTABLE = 8

    @property
    def label(self) -> str:
        """The lower-case name (``"converged"``, ...), as in `STATUS_NAMES`."""
        return self.name.lower()

    @property
    def message(self) -> str:
        """One sentence saying what the status means."""
        return _MESSAGES[self]


_MESSAGES = {
    Status.RUNNING: "the solve has not finished",
    Status.CONVERGED: "scaled KKT error <= tol and every unscaled tolerance met",
    Status.MAX_ITERATIONS: "iteration limit (max_iter) reached",
    Status.INFEASIBLE: (
        "restoration stalled at a point of positive constraint violation "
        "(a local minimiser of infeasibility; see max_violation)"
    ),
    Status.NONFINITE: (
        "NaN or inf in f, c or their derivatives at an iterate, or at every line-search trial point"
    ),
    Status.LINE_SEARCH_FAILED: "feasible point at which no trial step is acceptable",
    Status.RESTORATION_FAILED: "restoration phase exceeded max_resto_iter",
    Status.LINEAR_SOLVER_FAILED: "inertia correction exceeded delta_w_max",
    Status.DIVERGING: "|x| exceeded 1e20",
    Status.ACCEPTABLE: (
        "solved to an acceptable level only: the acceptable tolerances held for "
        "acceptable_iter iterations in a row at the smallest barrier parameter, "
        "the convergence tolerances did not"
    ),
}

RUNNING = Status.RUNNING
CONVERGED = Status.CONVERGED
MAX_ITERATIONS = Status.MAX_ITERATIONS
INFEASIBLE = Status.INFEASIBLE
NONFINITE = Status.NONFINITE
LINE_SEARCH_FAILED = Status.LINE_SEARCH_FAILED
RESTORATION_FAILED = Status.RESTORATION_FAILED
LINEAR_SOLVER_FAILED = Status.LINEAR_SOLVER_FAILED
DIVERGING = Status.DIVERGING
ACCEPTABLE = Status.ACCEPTABLE

#: code -> name, e.g. ``STATUS_NAMES[0] == "converged"``
STATUS_NAMES = {int(s): s.label for s in Status}


def status_name(status) -> str | list:
    """Readable name of a status code (nested list for a batch of codes)."""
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


class IterationHistory(eqx.Module):
    """The iteration table of a solve as arrays (`SolverOptions.history`).

    Entry ``k`` is row ``k`` of the verbose table: the iterate after ``k``
    iterations and the step that led to it (row 0: the start, no step).
    Rows past the last iterate, or past the buffer, are unrecorded
    (``recorded`` False, values NaN).  All fields have shape ``(H,)``, with
    ``H = SolverOptions.history``.

    Attributes:
      objective: unscaled objective.
      inf_pr: largest violation of the original constraints and bounds.
      inf_du: unscaled dual infeasibility.
      mu: barrier parameter the iterate was evaluated with.
      step_norm: ``max |dz|`` of the step taken to it.
      delta_w: Hessian perturbation of that step's inertia correction (0:
        none).
      alpha_primal, alpha_dual: that step's step sizes.
      restoration: the iterate is a restoration-phase iterate.
      recorded: the row holds an iterate.
    """

    objective: jax.Array
    inf_pr: jax.Array
    inf_du: jax.Array
    mu: jax.Array
    step_norm: jax.Array
    delta_w: jax.Array
    alpha_primal: jax.Array
    alpha_dual: jax.Array
    restoration: jax.Array
    recorded: jax.Array

    @classmethod
    def empty(cls, size: int):
        nan = jnp.full((size,), jnp.nan, jnp.float64)
        no = jnp.zeros((size,), bool)
        return cls(nan, nan, nan, nan, nan, nan, nan, nan, no, no)

    def to_dict(self) -> dict:
        """The recorded rows as numpy arrays, by field name (unbatched result)."""
        keep = np.asarray(self.recorded)
        if keep.ndim != 1:
            raise ValueError("to_dict needs the history of one solve, not of a batch")
        return {
            f.name: np.asarray(getattr(self, f.name))[keep]
            for f in dataclasses.fields(self)
            if f.name != "recorded"
        }


class Result(eqx.Module):
    """Outcome of a solve.  All leaves are arrays (batched under ``vmap``).

    Attributes:
      x: solution estimate, shape ``(n,)``.
      fun: objective at ``x`` (unscaled).
      converged: bool, True only if KKT tolerance and feasibility are met.
      status: int32 code of a `Status`; see `status_name`.
      iterations: interior-point iterations taken (restoration included).
      max_violation: largest violation of ``eq``, ``ineq`` and bounds at
        ``x`` (absolute, unscaled); the local infeasibility measure when
        ``status == infeasible``.
      kkt_residual: IPOPT-style scaled optimality error ``E_0`` at ``x``.
      dual_infeasibility: unscaled ``||grad L||_inf`` at ``x``.
      mu: final barrier parameter.
      multipliers: `Multipliers`.
      history: the `IterationHistory`, or None unless
        `SolverOptions.history` > 0.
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
    history: IterationHistory | None = None

    @property
    def status_name(self):
        return status_name(self.status)
