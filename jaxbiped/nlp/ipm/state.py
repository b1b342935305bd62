"""The interior-point loop's state: one `IterateState` is the carry of
the outer ``lax.while_loop``.

Everything the loop knows between iterations is here; what one iteration
derives from it (derivatives, the Newton system, the line search) lives in
the types of those parts.  ``f`` and ``c`` are the *scaled* objective and
constraints at ``z`` (objective times ``obj_scale``, rows times
``con_scale``); the multipliers ``y``, ``z_lower``, ``z_upper`` belong to
the scaled problem too (`output` unscales them).
"""

from __future__ import annotations

import equinox as eqx
import jax

from .filter import Filter


class IterateState(eqx.Module):
    """State between iterations (field order is the loop carry's).

    Attributes:
      z: primal iterate ``(x, s)``, shape ``(N,)``.
      y: multipliers of ``c``, shape ``(m,)``.
      z_lower, z_upper: bound multipliers, shape ``(N,)`` (0 where the
        bound is infinite).
      f: scaled objective at ``z``.
      c: scaled constraints at ``z``, shape ``(m,)``.
      mu: barrier parameter.
      filter: the line-search `Filter`.
      delta_w_last: last nonzero Hessian perturbation of the inertia
        correction (0: none yet).
      iteration: iterations taken (restoration included; multiplier
        estimates not).
      status: int32 `Status` code, ``RUNNING`` until
        the loop stops.
      in_restoration: the restoration phase is active.
      restoration_theta0: ``theta`` when restoration was entered.
      mu_restoration: the restoration phase's barrier parameter.
      stall_count: consecutive restoration iterations without a relative
        decrease of ``theta`` of 1e-6.
      restoration_iter: iterations of the current restoration phase.
      estimate_y: the next iteration is a least-squares estimate of ``y``.
      alpha_primal, alpha_dual, step_norm, delta_w_used: the last step's
        step sizes, ``max |dz|`` and Hessian perturbation (iteration table).
      acceptable_count: consecutive iterates that passed the acceptable
        test (`termination`).
      kkt_error: scaled optimality error ``E_0`` at ``z``.
      dual_inf: unscaled dual infeasibility at ``z``.
      obj_scale: objective scaling factor.
      con_scale: constraint row scaling factors, shape ``(m,)``.
      theta_max, theta_min: the filter's bounds on ``theta``.
      scaled: the first iteration has set the scaling and the slacks.
      history: the `IterationHistory` being recorded, or None
        (`SolverOptions.history` = 0).
    """

    z: jax.Array
    y: jax.Array
    z_lower: jax.Array
    z_upper: jax.Array
    f: jax.Array
    c: jax.Array
    mu: jax.Array
    filter: Filter
    delta_w_last: jax.Array
    iteration: jax.Array
    status: jax.Array
    in_restoration: jax.Array
    restoration_theta0: jax.Array
    mu_restoration: jax.Array
    stall_count: jax.Array
    restoration_iter: jax.Array
    estimate_y: jax.Array
    alpha_primal: jax.Array
    alpha_dual: jax.Array
    step_norm: jax.Array
    delta_w_used: jax.Array
    acceptable_count: jax.Array
    kkt_error: jax.Array
    dual_inf: jax.Array
    obj_scale: jax.Array
    con_scale: jax.Array
    theta_max: jax.Array
    theta_min: jax.Array
    scaled: jax.Array
    history: object = None
