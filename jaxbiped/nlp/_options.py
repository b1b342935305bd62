"""Solver options for `jaxbiped.nlp.minimize`.

``SolverOptions`` is a frozen (hashable) dataclass: it is a *static* argument
of the jitted solve, so changing an option recompiles; reusing the same
options object (or an equal one) reuses the compiled solver.
"""

from __future__ import annotations

import dataclasses
import math

from .linalg import (
    AbstractDerivatives,
    AbstractKKTSolver,
    DenseDerivatives,
    DenseKKTSolver,
)


@dataclasses.dataclass(frozen=True)
class SolverOptions:
    """Tolerances and algorithmic constants of the interior-point method.

    Defaults follow IPOPT (Waechter & Biegler 2006) where one exists.

    Attributes:
      tol: tolerance on the scaled KKT error ``E_0`` (IPOPT ``tol``).
      feas_tol: largest admissible violation of the *original* constraints
        and bounds (unscaled, absolute) for ``converged``.
      dual_inf_tol: unscaled dual infeasibility tolerance (IPOPT
        ``dual_inf_tol``).
      compl_inf_tol: unscaled complementarity tolerance.
      max_iter: maximum number of interior-point iterations (restoration
        iterations included).
      acceptable_tol: IPOPT's acceptable level, with ``acceptable_iter``,
        ``acceptable_dual_inf_tol``, ``acceptable_constr_viol_tol`` and
        ``acceptable_compl_inf_tol``: a solve whose iterates pass these looser tests
        (``E_0 <= acceptable_tol``, the unscaled dual infeasibility,
        violation and complementarity) ``acceptable_iter`` times in a row,
        with the barrier parameter at its floor, stops with status
        ``acceptable`` (not ``converged``); ``acceptable_iter = 0`` turns
        the test off.
      mu_init: initial barrier parameter (use e.g. 1e-6 for a warm start).
      bound_push: relative push of ``x0`` (and slacks) into the interior.
      warm_start_bound_push: push used instead when ``init_multipliers`` is
        given, so a warm start is not moved away from active bounds.
      warm_start_mult_floor: bound/inequality multipliers of a warm start are
        raised to at least ``warm_start_mult_floor * mu_init``.
      max_resto_iter: iterations allowed in one restoration phase.
      max_soc: second-order corrections allowed per line search (IPOPT
        ``max_soc``, whose default is 4; ours is 1, which the gait results
        were computed with).
      obj_scaling: apply IPOPT's gradient-based scaling (max gradient 100;
        the objective's factor from the gradient at x0 as given, the
        constraints' from the first iteration's Jacobian).
      verbose: print an IPOPT-like iteration table from inside the jit.
      history: record the first ``history`` rows of that table as arrays
        (``Result.history``, an `IterationHistory`); 0 (default) records
        none and compiles nothing for it.
      kkt_solver: an `AbstractKKTSolver`: factors and
        solves the regularised KKT system.
      derivatives: an `AbstractDerivatives`: evaluates
        gradient, Jacobian and Hessian.
      implicit_diff: how tangents of the solution are solved for
        (`implicit`): "pinv" (dense active-set pseudo-inverse),
        "kkt" (the barrier KKT system through ``kkt_solver``) or "auto"
        ("kkt" with the structured solver, else "pinv").
    """

    tol: float = 1e-8
    feas_tol: float = 1e-9
    dual_inf_tol: float = 1.0
    compl_inf_tol: float = 1e-4
    max_iter: int = 500
    acceptable_tol: float = 1e-6
    acceptable_iter: int = 15
    acceptable_dual_inf_tol: float = 1e10
    acceptable_constr_viol_tol: float = 1e-2
    acceptable_compl_inf_tol: float = 1e-2
    mu_init: float = 0.1
    bound_push: float = 1e-2
    warm_start_bound_push: float = 1e-6
    warm_start_mult_floor: float = 1e-2
    max_resto_iter: int = 200
    max_soc: int = 1
    obj_scaling: bool = True
    verbose: bool = False
    history: int = 0
    # Algorithmic constants (IPOPT names in comments).
    s_max: float = 100.0  # s_max in the scaled optimality error
    kappa_eps: float = 10.0  # barrier_tol_factor
    kappa_mu: float = 0.2  # mu_linear_decrease_factor
    theta_mu: float = 1.5  # mu_superlinear_decrease_power
    tau_min: float = 0.99  # tau_min (fraction to the boundary)
    kappa_sigma: float = 1e10  # kappa_sigma (bound multiplier safeguard)
    delta_w_0: float = 1e-4  # first_hessian_perturbation
    delta_w_min: float = 1e-20  # min_hessian_perturbation
    delta_w_max: float = 1e40  # max_hessian_perturbation
    delta_c_base: float = 1e-8  # jacobian_regularization_value (always on)
    kappa_c: float = 0.25  # jacobian_regularization_exponent
    max_filter: int = 100  # filter buffer size (oldest entries overwritten)
    kkt_solver: AbstractKKTSolver = dataclasses.field(default_factory=DenseKKTSolver)
    derivatives: AbstractDerivatives = dataclasses.field(default_factory=DenseDerivatives)
    implicit_diff: str = "auto"
    implicit_gmres_iter: int = 10  # GMRES steps per restart of the "kkt" tangent solve

    def __post_init__(self):
        for name in (
            "tol",
            "feas_tol",
            "dual_inf_tol",
            "compl_inf_tol",
            "mu_init",
            "acceptable_tol",
            "acceptable_dual_inf_tol",
            "acceptable_constr_viol_tol",
            "acceptable_compl_inf_tol",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"SolverOptions.{name} must be finite and > 0, got {value!r}")
        if self.implicit_diff not in ("auto", "pinv", "kkt"):
            raise ValueError(
                "SolverOptions.implicit_diff must be 'auto', 'pinv' or 'kkt', "
                f"got {self.implicit_diff!r}"
            )
        if int(self.max_iter) < 0:
            raise ValueError("SolverOptions.max_iter must be >= 0")
        if not (isinstance(self.acceptable_iter, int) and self.acceptable_iter >= 0):
            raise ValueError(
                f"SolverOptions.acceptable_iter must be an int >= 0, got {self.acceptable_iter!r}"
            )
        for name, base in (("kkt_solver", AbstractKKTSolver), ("derivatives", AbstractDerivatives)):
            if not isinstance(getattr(self, name), base):
                raise ValueError(
                    f"SolverOptions.{name} must be an instance of a subclass of "
                    f"{base.__name__}, got {type(getattr(self, name)).__name__}"
                )
        if (
            not (isinstance(self.history, int) and not isinstance(self.history, bool))
            or self.history < 0
        ):
            raise ValueError(f"SolverOptions.history must be an int >= 0, got {self.history!r}")
        if not (isinstance(self.max_soc, int) and self.max_soc >= 0):
            raise ValueError(f"SolverOptions.max_soc must be an int >= 0, got {self.max_soc!r}")
