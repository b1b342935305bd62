"""Single-support dynamics  D(q) q'' + C(q, q') q' + G(q) = B u.

Closed form, derived once in absolute link angles ``th = T q``: with the
link-centre coefficient matrix ``A`` (5 links x 5 angles, see `kinematics`) and
``W = A^T diag(m) A``,

    D_abs = W * cos(th_j - th_k) + diag(I)
    (C_abs th')_j = sum_k W_jk sin(th_j - th_k) th'_k^2
    G_abs_j = -g sin(th_j) (m^T A)_j

and ``D = T^T D_abs T``, ``C = T^T C_abs T``, ``G = T^T G_abs``. The torques
``u`` (4,) [N m] act on the relative joints q1..q4 (stance hip, swing hip,
stance knee, swing knee); the torso q5 is unactuated. Shapes: q, dq (5,),
u (4,); all functions are pure and jit/vmap/grad-friendly, including with
respect to `params`.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from . import kinematics as kin
from .params import BipedParams

_T = kin.ABS_FROM_Q
_B = np.vstack([np.eye(4), np.zeros((1, 4))])


def input_matrix():
    """B (5, 4): torque u_n acts on coordinate q_n for n = 1..4."""
    return jnp.asarray(_B)


def _w_matrix(params: BipedParams):
    A = kin.com_coefficients(params)
    return A.T @ (params.masses[:, None] * A)


def _abs_mass_matrix(th, params, W):
    dth = th[:, None] - th[None, :]
    return W * jnp.cos(dth) + jnp.diag(params.inertia)


def mass_matrix(q, params: BipedParams):
    """D(q) (5, 5), symmetric positive definite [kg m^2]."""
    th = kin.absolute_angles(q)
    return _T.T @ _abs_mass_matrix(th, params, _w_matrix(params)) @ _T


def coriolis_matrix(q, dq, params: BipedParams):
    """C(q, dq) (5, 5) with dD/dt - 2C skew-symmetric (Christoffel form)."""
    th = kin.absolute_angles(q)
    dth = kin.absolute_angles(dq)
    C_abs = _w_matrix(params) * jnp.sin(th[:, None] - th[None, :]) * dth[None, :]
    return _T.T @ C_abs @ _T


def coriolis_vector(q, dq, params: BipedParams):
    """C(q, dq) dq (5,), without forming C."""
    th = kin.absolute_angles(q)
    dth = kin.absolute_angles(dq)
    h_abs = (_w_matrix(params) * jnp.sin(th[:, None] - th[None, :])) @ dth**2
    return _T.T @ h_abs


def gravity_vector(q, params: BipedParams):
    """G(q) = dV/dq (5,) [N m]."""
    th = kin.absolute_angles(q)
    mA = params.masses @ kin.com_coefficients(params)
    return _T.T @ (-params.g * jnp.sin(th) * mA)


def _cholesky(M):
    """Lower Cholesky factor of a small SPD M as nested lists of scalars."""
    n = M.shape[0]
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        s = M[j, j] - sum(L[j][k] ** 2 for k in range(j))
        L[j][j] = jnp.sqrt(s)
        for i in range(j + 1, n):
            s = M[i, j] - sum(L[i][k] * L[j][k] for k in range(j))
            L[i][j] = s / L[j][j]
    return L


def _triangular_solves(L, b):
    """x with L L^T x = b (linear in b)."""
    n = len(L)
    y = [None] * n
    for i in range(n):
        y[i] = (b[i] - sum(L[i][k] * y[k] for k in range(i))) / L[i][i]
    x = [None] * n
    for i in reversed(range(n)):
        x[i] = (y[i] - sum(L[k][i] * x[k] for k in range(i + 1, n))) / L[i][i]
    return jnp.stack(x)


@jax.custom_jvp
def _cholesky_solve(M, b):
    """Solve M x = b for a small SPD M by an unrolled Cholesky.

    For 5x5 systems this fuses into a few dozen scalar ops, cheaper in XLA
    than a LAPACK call (which also wedged XLA's CPU thread pool under large
    vmaps here). The derivative rule reuses the factor,
    dx = M^-1 (db - dM x): differentiating through the unrolled factorisation
    instead made the NLP's Hessian-vector products 17x slower.
    """
    return _triangular_solves(_cholesky(M), b)


@_cholesky_solve.defjvp
def _cholesky_solve_jvp(primals, tangents):
    M, b = primals
    dM, db = tangents
    L = _cholesky(M)
    x = _triangular_solves(L, b)
    return x, _triangular_solves(L, db - dM @ x)


def forward_dynamics(q, dq, u, params: BipedParams):
    """Joint accelerations q'' (5,) [rad/s^2] = D^-1 (B u - C dq - G) by a Cholesky solve."""
    rhs = _B @ u - coriolis_vector(q, dq, params) - gravity_vector(q, params)
    return _cholesky_solve(mass_matrix(q, params), rhs)


def forward_dynamics_inputs(q, dq, us, params: BipedParams):
    """q'' (k, 5) at one state for k torque vectors ``us`` (k, 4).

    Row i equals ``forward_dynamics(q, dq, us[i], params)`` (the same scalar
    operations), but D(q), its factor and C dq + G are formed once: the
    collocation problem needs two inputs per knot, and its derivatives are
    dominated by these terms.
    """
    # same association as forward_dynamics, so each column rounds identically
    rhs = _B @ us.T - coriolis_vector(q, dq, params)[:, None] - gravity_vector(q, params)[:, None]
    return _cholesky_solve(mass_matrix(q, params), rhs).T


def state_derivative(x, u, params: BipedParams):
    """dx/dt (10,) for the state x = [q, dq] (10,)."""
    q, dq = x[:5], x[5:]
    return jnp.concatenate([dq, forward_dynamics(q, dq, u, params)])


def kinetic_energy(q, dq, params: BipedParams):
    """Kinetic energy (J), 0.5 dq^T D(q) dq."""
    return 0.5 * dq @ mass_matrix(q, params) @ dq


def potential_energy(q, params: BipedParams):
    """Gravitational potential energy (J), zero at stance-foot height."""
    com_y = kin.com_positions(q, params)[:, 1]
    return params.g * params.masses @ com_y


def total_energy(q, dq, params: BipedParams):
    """Kinetic plus potential energy (J)."""
    return kinetic_energy(q, dq, params) + potential_energy(q, params)


def _cross(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def angular_momentum(q, dq, params: BipedParams, point=(0.0, 0.0), point_velocity=(0.0, 0.0)):
    """Angular momentum (kg m^2/s, counter-clockwise positive) about `point` (2,).

    Velocities are measured in the frame where the stance foot is at rest, plus
    `point_velocity` subtracted, so a moving reference point can be used.
    """
    point = jnp.asarray(point, dtype=float)
    r = kin.com_positions(q, params) - point
    v = kin.velocity(q, dq, kin.com_coefficients(params)) - jnp.asarray(point_velocity, dtype=float)
    dth = kin.absolute_angles(dq)
    return params.masses @ _cross(r, v) + params.inertia @ dth


def stance_force(q, dq, u, params: BipedParams):
    """Ground reaction (2,) [N] on the stance foot, F = M (a_com - g_vec).

    Component 1 is the normal force F_y = M (y''_com + g).
    """
    return stance_force_from_accelerations(q, dq, forward_dynamics(q, dq, u, params), params)


def stance_force_from_accelerations(q, dq, ddq, params: BipedParams):
    """`stance_force` given the joint accelerations ddq (5,) instead of the torques."""
    a = kin.acceleration(q, dq, ddq, kin._mass_weighted(params))
    M = params.total_mass
    return M * a + jnp.stack([jnp.zeros_like(M), M * params.g])
