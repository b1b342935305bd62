"""Constrained NLP solver of jaxbiped: a JAX-native IPOPT-style interior-point
method (one jitted ``lax.while_loop``, exact autodiff derivatives, pluggable
KKT linear algebra, implicit differentiation of the solution).

Public API: `minimize`, `SolverOptions`, `Result`,
`Multipliers`, `IterationHistory`, the `Status` enumeration (its codes also as
``CONVERGED``, ...; `status_name`, `STATUS_NAMES`), and the
strategy classes: the bases `AbstractKKTSolver` /
`AbstractDerivatives`, the dense `DenseKKTSolver` (condensed
Cholesky, the default), `DenseLUKKTSolver` (LU of the unreduced matrix),
`DenseLDLKKTSolver` (LDL^T of the unreduced matrix in its rows' null space,
exact inertia counts) and `DenseDerivatives` (structured ones in `structured`, and the unreduced
block LDL^T of the structured KKT system in `block_ldl`).  The
algorithm's parts live in `ipm`.
"""

from ._minimize import minimize
from ._options import SolverOptions
from ._results import (
    ACCEPTABLE,
    CONVERGED,
    DIVERGING,
    INFEASIBLE,
    LINE_SEARCH_FAILED,
    LINEAR_SOLVER_FAILED,
    MAX_ITERATIONS,
    NONFINITE,
    RESTORATION_FAILED,
    STATUS_NAMES,
    IterationHistory,
    Multipliers,
    Result,
    Status,
    status_name,
)
from .block_ldl import DenseLDLKKTSolver
from .linalg import (
    AbstractDerivatives,
    AbstractKKTSolver,
    DenseDerivatives,
    DenseKKTSolver,
    DenseLUKKTSolver,
)

__all__ = [
    "minimize",
    "SolverOptions",
    "Result",
    "Multipliers",
    "IterationHistory",
    "status_name",
    "STATUS_NAMES",
    "Status",
    "AbstractKKTSolver",
    "AbstractDerivatives",
    "DenseKKTSolver",
    "DenseLUKKTSolver",
    "DenseLDLKKTSolver",
    "DenseDerivatives",
    "CONVERGED",
    "MAX_ITERATIONS",
    "INFEASIBLE",
    "NONFINITE",
    "LINE_SEARCH_FAILED",
    "RESTORATION_FAILED",
    "LINEAR_SOLVER_FAILED",
    "DIVERGING",
    "ACCEPTABLE",
]
