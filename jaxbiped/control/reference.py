"""The nominal gait as a time-indexed reference for feedback controllers.

The reference clock restarts at every impact. On interval k (t_k <= t <= t_{k+1})
the feed-forward torque is u_k (zero-order hold, as in the optimizer); the
simulator passes the interval index explicitly, so the torque never jumps to
u_{k+1} at the knot itself. States are interpolated linearly (default) or by a
cubic Hermite spline through the knot states and velocities.

After the nominal duration T (late touchdown), two holds are offered
(docs/formulation.md section 3):

- ``"still"`` (default): the reference stays at (q_N, dq_N) with zero
  reference acceleration;
- ``"torque"``: the reference stays at (q_N, dq_N) and the feed-forward keeps
  the last-interval torque u_{N-1} (the push-off spike).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

HOLDS = ("still", "torque")
INTERPOLATIONS = ("linear", "cubic")


class Reference(eqx.Module):
    """Knot data of a gait: `t` (N+1,), `q`, `dq` (N+1, 5), `u` (N, 4), plus options."""

    t: jax.Array = eqx.field(converter=jnp.asarray)
    q: jax.Array = eqx.field(converter=jnp.asarray)
    dq: jax.Array = eqx.field(converter=jnp.asarray)
    u: jax.Array = eqx.field(converter=jnp.asarray)
    hold: str = eqx.field(default="still", static=True)
    interpolation: str = eqx.field(default="linear", static=True)

    def __check_init__(self):
        if self.hold not in HOLDS:
            raise ValueError(f"Reference.hold must be one of {HOLDS}, got {self.hold!r}")
        if self.interpolation not in INTERPOLATIONS:
            raise ValueError(
                f"Reference.interpolation must be one of {INTERPOLATIONS}, got {self.interpolation!r}"
            )
        n = self.t.shape[-1] - 1
        for name, shape in (("q", (n + 1, 5)), ("dq", (n + 1, 5)), ("u", (n, 4))):
            if getattr(self, name).shape[-2:] != shape:
                raise ValueError(
                    f"Reference.{name} must have shape {shape} for {n + 1} knots, "
                    f"got {getattr(self, name).shape}"
                )

    @classmethod
    def from_solution(cls, sol, hold="still", interpolation="linear"):
        """Reference of a `GaitSolution` (zero-order-hold torques)."""
        u = jnp.asarray(sol.u)[: sol.q.shape[0] - 1]
        return cls(
            t=jnp.asarray(sol.t),
            q=jnp.asarray(sol.q),
            dq=jnp.asarray(sol.dq),
            u=u,
            hold=hold,
            interpolation=interpolation,
        )

    @property
    def knots(self) -> int:
        return self.t.shape[-1] - 1

    @property
    def duration(self):
        return self.t[-1]

    def state(self, t, k):
        """Reference (q, dq) at time t in interval k (k == N means past T)."""
        n = self.knots
        kk = jnp.clip(k, 0, n - 1)
        t0, t1 = self.t[kk], self.t[kk + 1]
        h = t1 - t0
        s = jnp.clip((t - t0) / h, 0.0, 1.0)
        q0, q1, v0, v1 = self.q[kk], self.q[kk + 1], self.dq[kk], self.dq[kk + 1]
        if self.interpolation == "linear":
            q = q0 + s * (q1 - q0)
            dq = v0 + s * (v1 - v0)
        else:
            h00, h10 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s
            h01, h11 = -2 * s**3 + 3 * s**2, s**3 - s**2
            q = h00 * q0 + h10 * h * v0 + h01 * q1 + h11 * h * v1
            d00, d10 = (6 * s**2 - 6 * s) / h, 3 * s**2 - 4 * s + 1
            d01, d11 = (-6 * s**2 + 6 * s) / h, 3 * s**2 - 2 * s
            dq = d00 * q0 + d10 * v0 + d01 * q1 + d11 * v1
        past = k >= n
        return (jnp.where(past, self.q[n], q), jnp.where(past, self.dq[n], dq))

    def torque(self, k):
        """Feed-forward torque on interval k; past T per `hold`."""
        n = self.knots
        u = self.u[jnp.clip(k, 0, n - 1)]
        if self.hold == "still":
            return jnp.where(k >= n, jnp.zeros_like(u), u)
        return u

    def still(self, k):
        """True where the reference is held still (zero reference acceleration)."""
        return (k >= self.knots) & (self.hold == "still")
