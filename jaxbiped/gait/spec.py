"""What gait to optimize: `GaitSpec` and the decision-variable `Trajectory`."""

from __future__ import annotations

import math

import equinox as eqx
import jax
import jax.numpy as jnp

SCHEMES = ("trapezoid_zoh", "trapezoid_foh", "backward_euler")
COSTS = ("cot", "u2")


class GaitSpec(eqx.Module):
    """The walking problem of docs/formulation.md section 2.

    **Fields** (SI units):

    - `duration`: step duration T (s), default 0.6.
    - `stride`: step length d (m), default 0.6 (so 1 m/s).
    - `knots`: number of intervals N (knots 0..N), default 60.
    - `clearance`: minimum swing-foot height (m) away from the ends, default 0.02.
    - `exempt`: knots at each end exempt from `clearance`, default 5.
    - `eps2`: COT smoothing eps^2 (W^2), default 0.01.
    - `scheme`: ``"trapezoid_zoh"`` (default, paper eqs. 5-6), ``"trapezoid_foh"``
      (first-order hold, needs u_N) or ``"backward_euler"``.
    - `cost`: ``"cot"`` (regularised cost of transport, default) or ``"u2"`` (sum u^2 h).
    - `torque_rate_weight`: weight of sum (u_{k+1} - u_k)^2, used with first-order hold
      (default 1e-4, reported separately from the COT); 0 elsewhere unless set.
    - `friction`: friction coefficient mu of the stance foot, or None (off).
    - `knee_limit`: if True, the knees may not hyperextend (q3, q4 <= 0).
    - `torque_bound`: |u| bound (N m) or None (off).
    - `redundant_constraints`: if True, also impose the two constraints that are implied
      by the others (swing foot at (-d, 0) at knot 0, height bounds at knots 0 and N).
      They change no feasible point but make the constraint Jacobian rank deficient.
    - `torque_scale`: the solver works in u / `torque_scale` (N m), the problem is
      unchanged (`nlp.minimize(x_scale=)`); default 1 (unscaled). It changes which
      local optimum a solve reaches: docs/solver.md, "Variable scaling of the torques". Static: each
      value compiles its own program.

    Shapes and the integration scheme are static (they change the compiled program);
    `duration`, `stride` and `eps2` are passed to the solver as traced data.
    """

    duration: float = 0.6
    stride: float = 0.6
    knots: int = eqx.field(default=60, static=True)
    clearance: float = 0.02
    exempt: int = eqx.field(default=5, static=True)
    eps2: float = 0.01
    scheme: str = eqx.field(default="trapezoid_zoh", static=True)
    cost: str = eqx.field(default="cot", static=True)
    torque_rate_weight: float | None = eqx.field(default=None, static=True)
    friction: float | None = eqx.field(default=None, static=True)
    knee_limit: bool = eqx.field(default=False, static=True)
    torque_bound: float | None = eqx.field(default=None, static=True)
    redundant_constraints: bool = eqx.field(default=False, static=True)
    torque_scale: float = eqx.field(default=1.0, static=True)

    def __check_init__(self):
        def positive(name, value):
            if isinstance(value, jax.core.Tracer):
                return
            if not (isinstance(value, (int, float)) or jnp.ndim(value) == 0):
                raise ValueError(f"GaitSpec.{name} must be a scalar, got {value!r}")
            if not math.isfinite(float(value)) or float(value) <= 0:
                raise ValueError(f"GaitSpec.{name} must be finite and positive, got {value!r}")

        positive("duration", self.duration)
        positive("torque_scale", self.torque_scale)
        positive("stride", self.stride)
        positive("eps2", self.eps2)
        if not isinstance(self.knots, int) or self.knots < 10:
            raise ValueError(f"GaitSpec.knots must be an integer >= 10, got {self.knots!r}")
        if not isinstance(self.exempt, int) or not 0 <= self.exempt < self.knots // 2:
            raise ValueError(
                f"GaitSpec.exempt must be an integer in [0, knots/2), got {self.exempt!r}"
            )
        if not isinstance(self.clearance, jax.core.Tracer) and not (
            math.isfinite(float(self.clearance)) and float(self.clearance) >= 0
        ):
            raise ValueError(f"GaitSpec.clearance must be finite and >= 0, got {self.clearance!r}")
        if self.scheme not in SCHEMES:
            raise ValueError(f"GaitSpec.scheme must be one of {SCHEMES}, got {self.scheme!r}")
        if self.cost not in COSTS:
            raise ValueError(f"GaitSpec.cost must be one of {COSTS}, got {self.cost!r}")
        for name in ("friction", "torque_bound"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(float(value)) and float(value) > 0):
                raise ValueError(
                    f"GaitSpec.{name} must be finite and positive, or None, got {value!r}"
                )
        w = self.torque_rate_weight
        if w is not None and not (math.isfinite(float(w)) and float(w) >= 0):
            raise ValueError(
                f"GaitSpec.torque_rate_weight must be finite and >= 0, or None, got {w!r}"
            )

    @property
    def n_inputs(self) -> int:
        """Number of torque knots: N for zero-order hold, N + 1 for first-order hold."""
        return self.knots + 1 if self.scheme == "trapezoid_foh" else self.knots

    @property
    def rate_weight(self) -> float:
        if self.torque_rate_weight is not None:
            return float(self.torque_rate_weight)
        return 1e-4 if self.scheme == "trapezoid_foh" else 0.0

    def options_summary(self) -> dict:
        """The problem options as plain data, for reports and metadata files."""
        return {
            "duration": float(self.duration),
            "stride": float(self.stride),
            "knots": self.knots,
            "clearance": float(self.clearance),
            "exempt": self.exempt,
            "eps2": float(self.eps2),
            "scheme": self.scheme,
            "cost": self.cost,
            "torque_rate_weight": self.rate_weight,
            "friction": self.friction,
            "knee_limit": self.knee_limit,
            "torque_bound": self.torque_bound,
            "redundant_constraints": self.redundant_constraints,
            "torque_scale": float(self.torque_scale),
        }


class Trajectory(eqx.Module):
    """Decision variables: knot states and torques.

    Attributes:
        q: (N+1, 5) rad.
        dq: (N+1, 5) rad/s.
        u: (N, 4) N m (N+1 rows with first-order hold).

    Flattened with `jax.flatten_util.ravel_pytree` the order is
    q_0..q_N, dq_0..dq_N, u_0.. (row-major), the order the CasADi baseline uses too.
    """

    q: jax.Array
    dq: jax.Array
    u: jax.Array

    def times(self, duration) -> jax.Array:
        """Knot times (N+1,) in s."""
        return jnp.linspace(0.0, duration, self.q.shape[0])
