"""Kinematics of the planar 5-link biped, stance foot at the origin.

Notation (docs/formulation.md section 1; zero-based here): ``q = [q1 .. q5]`` is
``q[0]`` stance hip, ``q[1]`` swing hip, ``q[2]`` stance knee, ``q[3]`` swing
knee (all relative), ``q[4]`` torso (absolute, from the upward vertical).
Absolute link angles ``th = T q`` follow the link order of `BipedParams`
(stance femur, swing femur, stance tibia, swing tibia, torso). The unit vector
of a link is ``e(th) = (-sin th, cos th)``; x points forward, y up.

Every body point is a constant combination ``sum_j a_j e(th_j)`` of the link
directions; ``a`` (5,) is its *coefficient vector*. Velocities and Jacobians
follow in closed form from ``de/dth = n(th) = (-cos th, -sin th)``.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .params import BipedParams

#: th = ABS_FROM_Q @ q (absolute link angles from generalised coordinates).
ABS_FROM_Q = np.array(
    [
        [1, 0, 0, 0, 1],  # stance femur  q5 + q1
        [0, 1, 0, 0, 1],  # swing femur   q5 + q2
        [1, 0, 1, 0, 1],  # stance tibia  q5 + q1 + q3
        [0, 1, 0, 1, 1],  # swing tibia   q5 + q2 + q4
        [0, 0, 0, 0, 1],  # torso         q5
    ],
    dtype=float,
)

#: Leg relabelling at impact: q1 <-> q2, q3 <-> q4, q5 unchanged.
RELABEL = np.eye(5)[[1, 0, 3, 2, 4]]

#: Rows of `joint_positions`.
JOINT_NAMES = ("stance_foot", "stance_knee", "hip", "swing_knee", "swing_foot", "head")

#: Names accepted by `point_coefficients` for named body points.
LINK_NAMES = ("stance_femur", "swing_femur", "stance_tibia", "swing_tibia", "torso")


def absolute_angles(q):
    """Absolute link angles (rad), shape (..., 5), in `BipedParams` link order."""
    return jnp.asarray(q) @ ABS_FROM_Q.T


def _unit(th):
    """e(th) = (-sin th, cos th), shape th.shape + (2,)."""
    return jnp.stack([-jnp.sin(th), jnp.cos(th)], axis=-1)


def _normal(th):
    """n(th) = de/dth = (-cos th, -sin th)."""
    return jnp.stack([-jnp.cos(th), -jnp.sin(th)], axis=-1)


#: `joint_coefficients` = _JOINT_SIGNS * lengths: each joint of `JOINT_NAMES`
#: is reached from the stance foot by adding or subtracting whole links.
_JOINT_SIGNS = np.array(
    [
        [0, 0, 0, 0, 0],  # stance foot
        [0, 0, -1, 0, 0],  # stance knee
        [-1, 0, -1, 0, 0],  # hip
        [-1, 1, -1, 0, 0],  # swing knee
        [-1, 1, -1, 1, 0],  # swing foot
        [-1, 0, -1, 0, 1],  # head
    ],
    dtype=float,
)

#: Row of `_JOINT_SIGNS` of each link's proximal joint: hip (femurs, torso), knees (tibias).
_PROXIMAL = np.array([2, 2, 1, 3, 2])


def joint_coefficients(params: BipedParams):
    """Coefficient vectors (6, 5) of the points named in `JOINT_NAMES`."""
    # one product rather than a stack per entry: these terms sit inside every
    # model call of the NLP's derivatives, so their op count is compile time
    return _JOINT_SIGNS * params.lengths


def com_coefficients(params: BipedParams):
    """Coefficient vectors (5, 5) of the link centres of mass (row = link)."""
    return _JOINT_SIGNS[_PROXIMAL] * params.lengths + jnp.diag(params.com)


def point_coefficients(params: BipedParams, link, s):
    """Coefficient vector of the point `s` metres along `link` from its proximal joint.

    `link` is an index 0..4 or a name from `LINK_NAMES`; proximal joints are the
    hip (femurs, torso) and the knees (tibias). Broadcasts over `link` and `s`.
    """
    if isinstance(link, str):
        if link not in LINK_NAMES:
            raise ValueError(f"link must be one of {LINK_NAMES} or 0..4, got {link!r}")
        link = LINK_NAMES.index(link)
    proximal = joint_coefficients(params)[_PROXIMAL]
    link = jnp.asarray(link)
    s = jnp.asarray(s, dtype=float)
    return proximal[link] + s[..., None] * jnp.eye(5)[link]


def position(q, coeffs):
    """Position (..., 2) in m of the point(s) with coefficient vector(s) `coeffs` (..., 5)."""
    e = _unit(absolute_angles(q))  # (5, 2)
    return jnp.einsum("...j,jk->...k", coeffs, e)


def jacobian(q, coeffs):
    """d position / d q, shape (..., 2, 5)."""
    n = _normal(absolute_angles(q))  # (5, 2)
    # d/dq_k sum_j a_j e(th_j) = sum_j a_j n_j T_jk
    return jnp.einsum("...j,jd,jk->...dk", coeffs, n, ABS_FROM_Q)


def velocity(q, dq, coeffs):
    """Velocity (..., 2) in m/s of the point(s) with coefficient vector(s) `coeffs`."""
    th = absolute_angles(q)
    dth = absolute_angles(dq)
    return jnp.einsum("...j,jd->...d", coeffs, _normal(th) * dth[:, None])


def acceleration(q, dq, ddq, coeffs):
    """Acceleration (..., 2) in m/s^2; uses d n / dth = -e."""
    th = absolute_angles(q)
    dth = absolute_angles(dq)
    ddth = absolute_angles(ddq)
    terms = _normal(th) * ddth[:, None] - _unit(th) * (dth**2)[:, None]
    return jnp.einsum("...j,jd->...d", coeffs, terms)


def joint_positions(q, params: BipedParams):
    """Positions (6, 2) of the points in `JOINT_NAMES` (stance foot at the origin)."""
    return position(q, joint_coefficients(params))


def com_positions(q, params: BipedParams):
    """Link centres of mass (5, 2), rows in link order."""
    return position(q, com_coefficients(params))


def _mass_weighted(params: BipedParams):
    return params.masses @ com_coefficients(params) / params.total_mass


def com_position(q, params: BipedParams):
    """Whole-body centre of mass (2,) in m."""
    return position(q, _mass_weighted(params))


def com_velocity(q, dq, params: BipedParams):
    """Whole-body centre-of-mass velocity (2,) in m/s."""
    return velocity(q, dq, _mass_weighted(params))


def com_jacobian(q, params: BipedParams):
    """d com / d q, shape (2, 5)."""
    return jacobian(q, _mass_weighted(params))


def swing_foot_position(q, params: BipedParams):
    """Swing foot (2,) in m relative to the stance foot."""
    return position(q, joint_coefficients(params)[4])


def swing_foot_velocity(q, dq, params: BipedParams):
    """Swing foot velocity (2,) in m/s."""
    return velocity(q, dq, joint_coefficients(params)[4])


def swing_foot_jacobian(q, params: BipedParams):
    """d swing_foot / d q, shape (2, 5)."""
    return jacobian(q, joint_coefficients(params)[4])


def point_position(q, params: BipedParams, link, s):
    """Position (2,) of the point `s` m along `link` (see `point_coefficients`)."""
    return position(q, point_coefficients(params, link, s))


def point_jacobian(q, params: BipedParams, link, s):
    """Jacobian (2, 5) of the point `s` m along `link` with respect to q."""
    return jacobian(q, point_coefficients(params, link, s))


def point_velocity(q, dq, params: BipedParams, link, s):
    """Velocity (2,) of the point `s` m along `link`."""
    return velocity(q, dq, point_coefficients(params, link, s))
