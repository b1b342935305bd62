"""Constrained NLP solver of jaxbiped: a JAX-native IPOPT-style interior-point
method (one jitted ``lax.while_loop``, exact autodiff derivatives, pluggable
KKT linear algebra, implicit differentiation of the solution).

Public API: :func:`minimize`, :class:`SolverOptions`, :class:`Result`,
:class:`Multipliers`, :func:`status_name`, the strategy classes
:class:`DenseKKTSolver` / :class:`DenseDerivatives` (see :mod:`.linalg` for
the interfaces a structured solver implements) and the status codes.
"""

from ._minimize import minimize
from ._options import SolverOptions
from ._results import (CONVERGED, DIVERGING, INFEASIBLE, LINE_SEARCH_FAILED,
                       LINEAR_SOLVER_FAILED, MAX_ITERATIONS, NONFINITE,
                       RESTORATION_FAILED, STATUS_NAMES, Multipliers, Result,
                       status_name)
from .linalg import DenseDerivatives, DenseKKTSolver

__all__ = [
    "minimize", "SolverOptions", "Result", "Multipliers", "status_name", "STATUS_NAMES",
    "DenseKKTSolver", "DenseDerivatives", "CONVERGED", "MAX_ITERATIONS", "INFEASIBLE",
    "NONFINITE", "LINE_SEARCH_FAILED", "RESTORATION_FAILED", "LINEAR_SOLVER_FAILED",
    "DIVERGING",
]
