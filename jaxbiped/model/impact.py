"""Rigid, perfectly inelastic swing-foot impact with leg relabelling.

Extended coordinates ``q_e = [q, p]`` add the stance-foot position p (2,).
With ``D_e = [[D, Jm^T], [Jm, M I]]`` (``Jm = sum_i m_i J_com_i``) and
``E = [J_swing_foot, I]`` the Jacobian of the swing-foot position, the impact
solves (Westervelt & Grizzle, *Feedback Control of Dynamic Bipedal Robot
Locomotion*, sec. 3.4; Hurmuzlu & Marghitu 1994)

    D_e (dq_e+ - dq_e-) = E^T F,    E dq_e+ = 0,

with dq_e- = [dq-, 0] (the stance foot is at rest before impact), F the
impulse (N s) at the touching foot. The old stance foot lifts off with
velocity dp+ and the legs swap roles: ``q+ = R q-``, ``dq+ = R dq_e+[:5]``.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp

from . import kinematics as kin
from .dynamics import mass_matrix
from .params import BipedParams


class ImpactResult(eqx.Module):
    """Outcome of `impact`.

    Attributes:
        q_plus, dq_plus: (5,) state after impact, legs relabelled.
        impulse: (2,) N s, impulse on the touching foot (tangential, normal).
        liftoff_velocity: (2,) m/s, velocity of the old stance foot just after impact
            (its y component must be >= 0 for a physical impact).
        dq_plus_unlabelled: (5,) velocities after impact, before relabelling.
    """

    q_plus: jax.Array
    dq_plus: jax.Array
    impulse: jax.Array
    liftoff_velocity: jax.Array
    dq_plus_unlabelled: jax.Array


def relabel(q):
    """Swap the legs: q1 <-> q2, q3 <-> q4 (its own inverse)."""
    return jnp.asarray(q) @ kin.RELABEL.T


def impact(q, dq_minus, params: BipedParams) -> ImpactResult:
    """Impact of the swing foot at configuration q (5,) with velocities dq_minus (5,)."""
    D = mass_matrix(q, params)
    Jm = params.total_mass * kin.com_jacobian(q, params)
    M = params.total_mass * jnp.eye(2)
    De = jnp.block([[D, Jm.T], [Jm, M]])
    E = jnp.concatenate([kin.swing_foot_jacobian(q, params), jnp.eye(2)], axis=1)
    kkt = jnp.block([[De, -E.T], [E, jnp.zeros((2, 2))]])
    dqe_minus = jnp.concatenate([dq_minus, jnp.zeros(2)])
    rhs = jnp.concatenate([De @ dqe_minus, jnp.zeros(2)])
    sol = jnp.linalg.solve(kkt, rhs)
    dq_plus_unlabelled = sol[:5]
    return ImpactResult(
        q_plus=relabel(q),
        dq_plus=relabel(dq_plus_unlabelled),
        impulse=sol[7:9],
        liftoff_velocity=sol[5:7],
        dq_plus_unlabelled=dq_plus_unlabelled,
    )


def impact_map(q, dq_minus, params: BipedParams):
    """(q+, dq+) after the impact and relabelling; see `impact` for the impulse."""
    res = impact(q, dq_minus, params)
    return res.q_plus, res.dq_plus
