"""Partial feedback linearisation (paper eq. 11) and simple controllers.

PFL linearises the outputs ``y = S q`` (swing hip, stance tibia relative to
the torso, swing knee, torso), with

    S = [[0 1 0 0 0], [1 0 1 0 0], [0 0 0 1 0], [0 0 0 0 1]].

From D q'' = B u - h (h = C q' + G), y'' = S D^-1 B u - S D^-1 h, and the
controller asks for y'' = S q''_ref + v with
v = -Kp (y - y_des) - Kd (y' - y'_des), Kp = wn^2, Kd = 2 zeta wn:

    u = (S D^-1 B)^-1 (S q''_ref + v + S D^-1 h).

**How eq. 11 is read:** q''_ref is the nominal acceleration at the reference
state, q''_ref = f(q_des, q'_des, U_ff). On the nominal trajectory v = 0 and
the formula returns exactly U_ff. When the reference is held still past T
(`Reference.hold == "still"`), q''_ref = 0.

Controllers are callables ``controller(t, k, q, dq, params) -> u (4,)`` with
t the time since the last impact and k the interval index (N past T).
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import model
from .reference import Reference

#: Output matrix S of the PFL (paper eq. 11).
S_MATRIX = np.array(
    [[0, 1, 0, 0, 0], [1, 0, 1, 0, 0], [0, 0, 0, 1, 0], [0, 0, 0, 0, 1]], dtype=float
)


class PFL(eqx.Module):
    """PFL tracking of a `Reference` with natural frequency `wn` (rad/s), damping `zeta`."""

    reference: Reference
    wn: jax.Array
    zeta: jax.Array

    def __init__(self, reference: Reference, wn, zeta=1.0):
        self.reference = reference
        self.wn = jnp.asarray(wn, dtype=float)
        self.zeta = jnp.asarray(zeta, dtype=float)

    def __check_init__(self):
        for name in ("wn", "zeta"):
            v = getattr(self, name)
            if not isinstance(v, jax.core.Tracer) and not np.all(np.asarray(v) > 0):
                raise ValueError(f"PFL.{name} must be positive, got {np.asarray(v).tolist()}")

    def __call__(self, t, k, q, dq, params):
        ref = self.reference
        q_des, dq_des = ref.state(t, k)
        u_ff = ref.torque(k)
        ddq_ref = model.forward_dynamics(q_des, dq_des, u_ff, params)
        ddq_ref = jnp.where(ref.still(k), jnp.zeros_like(ddq_ref), ddq_ref)
        kp, kd = self.wn**2, 2.0 * self.zeta * self.wn
        S = jnp.asarray(S_MATRIX)
        v = -kp * (S @ (q - q_des)) - kd * (S @ (dq - dq_des))
        D = model.mass_matrix(q, params)
        h = model.coriolis_vector(q, dq, params) + model.gravity_vector(q, params)
        Dinv_B = jnp.linalg.solve(D, model.input_matrix())
        Dinv_h = jnp.linalg.solve(D, h)
        return jnp.linalg.solve(S @ Dinv_B, S @ ddq_ref + v + S @ Dinv_h)


class FeedForward(eqx.Module):
    """Open loop: the reference's feed-forward torque only."""

    reference: Reference

    def __call__(self, t, k, q, dq, params):
        return self.reference.torque(k)


class Passive(eqx.Module):
    """Zero torque (for tests of the simulator)."""

    def __call__(self, t, k, q, dq, params):
        return jnp.zeros(4, dtype=q.dtype)
