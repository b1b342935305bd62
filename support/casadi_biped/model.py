"""Planar 5-link biped of docs/formulation.md section 1, in CasADi, as closed form.

Notation
--------
q = [q1 q2 q3 q4 q5]: stance hip, swing hip, stance knee, swing knee (all
relative), torso (absolute, from the upward vertical). Angles CCW positive.
Absolute link angles th = T q:

    th1 = q5+q1 (stance femur, hip->knee)   th2 = q5+q2 (swing femur, hip->knee)
    th3 = q5+q1+q3 (stance tibia, knee->foot) th4 = q5+q2+q4 (swing tibia)
    th5 = q5 (torso, hip->head)

with direction vector e(th) = (-sin th, cos th). Stance foot at the origin.
Every point of interest is a constant combination p = sum_j A_j e(th_j); the
rows of ``_COM_COEFFS`` give the link centres of mass, ``_FOOT_COEFFS`` the
swing foot. With W = sum_i m_i A_i^T A_i (5x5) the kinetic energy is
1/2 dth^T (W .* cos(th_j - th_k) + diag(I)) dth, which gives

    D_abs = W .* cos(th_j - th_k) + diag(I)
    h_abs_j = sum_k W_jk sin(th_j - th_k) dth_k^2          (Coriolis/centrifugal)
    G_abs_j = -g sin(th_j) sum_i m_i A_ij                   (gravity)

and in q-coordinates D = T^T D_abs T, C q' = T^T h_abs, G = T^T G_abs,
D q'' + C q' + G = B u, B = [I4; 0]. Masses m = [m1..m5] (kg) are inputs of
every function, so one compiled graph serves every mass set; inertias are
m L^2 / 12 (uniform rods).

The impact map uses extended coordinates q_e = [q; p0] (p0 the stance foot
position): D_e (dq_e+ - dq_e-) = E^T F, E dq_e+ = 0, E = d foot_sw / d q_e,
solved by a Schur complement on a 7x7 Cholesky factorisation. After it the legs
are relabelled (q1<->q2, q3<->q4).

The public objects are ``casadi.Function`` instances built once on import
(SX graphs, exact derivatives available), plus numpy wrappers.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

G_ACC = 9.81
LENGTHS = np.array([0.40, 0.40, 0.43, 0.43, 0.77])  # femur st, femur sw, tibia st, tibia sw, torso
COMS = np.array([0.20, 0.20, 0.215, 0.215, 0.385])  # COM distance from proximal joint

#: Paper mass sets (kg): [m1, m2, m3, m4, m5], and the paper's Table II COT.
PAPER_MASS_SETS = {
    1: np.array([7.0, 7.0, 7.0, 7.0, 42.0]),
    2: np.array([5.0, 5.0, 7.0, 7.0, 46.0]),
    3: np.array([7.0, 7.0, 5.0, 5.0, 46.0]),
    4: np.array([5.0, 5.0, 5.0, 5.0, 50.0]),
    5: np.array([7.0, 7.0, 3.0, 3.0, 50.0]),
}
PAPER_COT = {1: 0.0992, 2: 0.0996, 3: 0.0861, 4: 0.0853, 5: 0.0705}

#: th = T q
T_MAT = np.array(
    [
        [1, 0, 0, 0, 1],
        [0, 1, 0, 0, 1],
        [1, 0, 1, 0, 1],
        [0, 1, 0, 1, 1],
        [0, 0, 0, 0, 1],
    ],
    dtype=float,
)
#: leg relabelling permutation (an involution)
RELABEL = np.array(
    [
        [0, 1, 0, 0, 0],
        [1, 0, 0, 0, 0],
        [0, 0, 0, 1, 0],
        [0, 0, 1, 0, 0],
        [0, 0, 0, 0, 1],
    ],
    dtype=float,
)
B_MAT = np.vstack([np.eye(4), np.zeros((1, 4))])


def _point_coeffs():
    L1, L2, L3, L4, L5 = LENGTHS
    c1, c2, c3, c4, c5 = COMS
    A = np.zeros((5, 5))  # row i: COM of link i; column j: coefficient of e(th_j)
    A[0] = [-(L1 - c1), 0, -L3, 0, 0]  # stance femur: hip + c1 e1, hip = -L3 e3 - L1 e1
    A[1] = [-L1, c2, -L3, 0, 0]  # swing femur: hip + c2 e2
    A[2] = [0, 0, -(L3 - c3), 0, 0]  # stance tibia: knee_st + c3 e3
    A[3] = [-L1, L2, -L3, c4, 0]  # swing tibia: hip + L2 e2 + c4 e4
    A[4] = [-L1, 0, -L3, 0, c5]  # torso: hip + c5 e5
    foot = np.array([-L1, L2, -L3, L4, 0.0])  # swing foot: hip + L2 e2 + L4 e4
    hip = np.array([-L1, 0, -L3, 0, 0.0])
    return A, foot, hip


_COM_COEFFS, _FOOT_COEFFS, _HIP_COEFFS = _point_coeffs()


# --------------------------------------------------------------------------
# expression builders (work for SX and MX arguments)
# --------------------------------------------------------------------------
def abs_angles(q):
    return ca.mtimes(ca.DM(T_MAT), q)


def mass_terms(m):
    """W (5x5), b_j = sum_i m_i A_ij (5,), inertias (5,), total mass M."""
    A = ca.DM(_COM_COEFFS)
    W = ca.mtimes(ca.mtimes(A.T, ca.diag(m)), A)
    b = ca.mtimes(A.T, m)
    inertia = m * ca.DM(LENGTHS**2 / 12.0)
    return W, b, inertia, ca.sum1(m)


def point(q, coeffs):
    """Position sum_j coeffs_j e(th_j) of a point fixed on the chain (2,)."""
    th = abs_angles(q)
    x = -ca.dot(ca.DM(coeffs), ca.sin(th))
    y = ca.dot(ca.DM(coeffs), ca.cos(th))
    return ca.vertcat(x, y)


def point_jacobian(q, coeffs):
    """d point / d q (2x5): columns of d e(th_j)/d th_j = (-cos, -sin), times T."""
    th = abs_angles(q)
    c = ca.DM(coeffs)
    Jth = ca.vertcat((-c * ca.cos(th)).T, (-c * ca.sin(th)).T)
    return ca.mtimes(Jth, ca.DM(T_MAT))


def dynamics_terms(q, dq, m):
    """D (5x5), bias = C q' + G (5,) in q-coordinates."""
    th = abs_angles(q)
    dth = abs_angles(dq)
    W, b, inertia, _ = mass_terms(m)
    Dabs = ca.MX(5, 5) if isinstance(q, ca.MX) else ca.SX(5, 5)
    h = []
    for j in range(5):
        hj = 0
        for k in range(5):
            if j == k:
                Dabs[j, k] = W[j, j] + inertia[j]
            else:
                Dabs[j, k] = W[j, k] * ca.cos(th[j] - th[k])
                hj = hj + W[j, k] * ca.sin(th[j] - th[k]) * dth[k] ** 2
        h.append(hj)
    h = ca.vertcat(*h)
    Gabs = -G_ACC * ca.sin(th) * b
    Tm = ca.DM(T_MAT)
    D = ca.mtimes(ca.mtimes(Tm.T, Dabs), Tm)
    bias = ca.mtimes(Tm.T, h + Gabs)
    return D, bias


def chol_solve(A, rhs):
    """Solve A x = rhs for SPD A with an unrolled Cholesky factorisation.

    Closed form, no pivoting, no branches: compact in SX and exact to
    differentiate. rhs may have several columns.
    """
    n = A.shape[0]
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        s = A[j, j]
        for k in range(j):
            s = s - L[j][k] ** 2
        L[j][j] = ca.sqrt(s)
        for i in range(j + 1, n):
            s = A[i, j]
            for k in range(j):
                s = s - L[i][k] * L[j][k]
            L[i][j] = s / L[j][j]
    cols = []
    for c in range(rhs.shape[1]):
        y = [None] * n
        for i in range(n):
            s = rhs[i, c]
            for k in range(i):
                s = s - L[i][k] * y[k]
            y[i] = s / L[i][i]
        x = [None] * n
        for i in reversed(range(n)):
            s = y[i]
            for k in range(i + 1, n):
                s = s - L[k][i] * x[k]
            x[i] = s / L[i][i]
        cols.append(ca.vertcat(*x))
    return ca.horzcat(*cols)


def accel(q, dq, u, m, solve="chol"):
    """q'' = D^-1 (B u - C q' - G). solve='chol' (closed form) or 'solve' (casadi.solve)."""
    D, bias = dynamics_terms(q, dq, m)
    rhs = ca.mtimes(ca.DM(B_MAT), u) - bias
    if solve == "chol":
        return chol_solve(D, rhs)
    return ca.solve(D, rhs)


def com_y_accel(q, dq, ddq, m):
    th = abs_angles(q)
    dth = abs_angles(dq)
    ddth = abs_angles(ddq)
    _, b, _, M = mass_terms(m)
    # y_com = (1/M) sum_j b_j cos th_j
    return ca.dot(b, -ca.sin(th) * ddth - ca.cos(th) * dth**2) / M


def normal_force(q, dq, u, m, solve="chol"):
    """Stance normal force F_y = M (y''_com + g) (N)."""
    ddq = accel(q, dq, u, m, solve)
    M = ca.sum1(m)
    return M * (com_y_accel(q, dq, ddq, m) + G_ACC)


def extended_inertia(q, m):
    """D_e (7x7) for q_e = [q; x0; y0] with stance foot position p0 = (x0, y0)."""
    th = abs_angles(q)
    W, b, inertia, M = mass_terms(m)
    D, _ = dynamics_terms(q, ca.DM.zeros(5) if not isinstance(q, ca.MX) else ca.MX.zeros(5), m)
    # coupling: v0 . sum_j b_j e'(th_j) dth_j, e' = (-cos, -sin)
    Bv = ca.horzcat(-b * ca.cos(th), -b * ca.sin(th))  # 5x2 in th-coordinates
    Bq = ca.mtimes(ca.DM(T_MAT).T, Bv)  # 5x2
    top = ca.horzcat(D, Bq)
    bot = ca.horzcat(Bq.T, M * ca.DM.eye(2))
    return ca.vertcat(top, bot)


def impact(q, dq, m, solve="chol"):
    """Impact of the swing foot, then relabelling.

    Returns (q_plus, dq_plus, impulse (2,) on the robot at the touching foot,
    velocity (2,) of the old stance foot just after impact, before relabelling
    it is the lifting foot).
    """
    De = extended_inertia(q, m)
    E = ca.horzcat(point_jacobian(q, _FOOT_COEFFS), ca.DM.eye(2))  # 2x7
    dqe = ca.vertcat(dq, 0, 0)
    if solve == "chol":
        X = chol_solve(De, E.T)  # D_e^-1 E^T, 7x2
        S = ca.mtimes(E, X)  # 2x2 SPD
        r = -ca.mtimes(E, dqe)
        det = S[0, 0] * S[1, 1] - S[0, 1] * S[1, 0]
        F = ca.vertcat(S[1, 1] * r[0] - S[0, 1] * r[1], -S[1, 0] * r[0] + S[0, 0] * r[1]) / det
        dqe_plus = dqe + ca.mtimes(X, F)
    else:
        K = ca.vertcat(ca.horzcat(De, -E.T), ca.horzcat(E, ca.DM.zeros(2, 2)))
        sol = ca.solve(K, ca.vertcat(ca.mtimes(De, dqe), 0, 0))
        dqe_plus, F = sol[:7], sol[7:]
    R = ca.DM(RELABEL)
    q_plus = ca.mtimes(R, q)
    dq_plus = ca.mtimes(R, dqe_plus[:5])
    return q_plus, dq_plus, F, dqe_plus[5:7]


def energy(q, dq, m):
    """Kinetic and potential energy (J), stance foot at the origin."""
    D, _ = dynamics_terms(q, dq, m)
    ke = 0.5 * ca.dot(dq, ca.mtimes(D, dq))
    th = abs_angles(q)
    _, b, _, _ = mass_terms(m)
    pe = G_ACC * ca.dot(b, ca.cos(th))
    return ke, pe


def angular_momentum(q, dq, m, about):
    """Angular momentum (z) about the point `about` (2,), stance foot pinned at the origin."""
    dth = abs_angles(dq)
    A = _COM_COEFFS
    _, _, inertia, _ = mass_terms(m)
    H = 0
    for i in range(5):
        p = point(q, A[i])
        v = ca.mtimes(point_jacobian(q, A[i]), dq)
        r = p - about
        H = H + m[i] * (r[0] * v[1] - r[1] * v[0]) + inertia[i] * dth[i]
    return H


# --------------------------------------------------------------------------
# casadi.Function objects (SX, closed form)
# --------------------------------------------------------------------------
def _build():
    q = ca.SX.sym("q", 5)
    dq = ca.SX.sym("dq", 5)
    u = ca.SX.sym("u", 4)
    m = ca.SX.sym("m", 5)
    fns = {}
    D, bias = dynamics_terms(q, dq, m)
    fns["mass_matrix"] = ca.Function("mass_matrix", [q, m], [D], ["q", "m"], ["D"])
    fns["bias"] = ca.Function("bias", [q, dq, m], [bias], ["q", "dq", "m"], ["bias"])
    fns["forward_dynamics"] = ca.Function(
        "forward_dynamics", [q, dq, u, m], [accel(q, dq, u, m)], ["q", "dq", "u", "m"], ["ddq"]
    )
    fns["normal_force"] = ca.Function(
        "normal_force", [q, dq, u, m], [normal_force(q, dq, u, m)], ["q", "dq", "u", "m"], ["Fy"]
    )
    qp, dqp, F, v_old = impact(q, dq, m)
    fns["impact"] = ca.Function(
        "impact",
        [q, dq, m],
        [qp, dqp, F, v_old],
        ["q", "dq", "m"],
        ["q_plus", "dq_plus", "impulse", "v_old_stance"],
    )
    fns["swing_foot"] = ca.Function("swing_foot", [q], [point(q, _FOOT_COEFFS)], ["q"], ["p"])
    fns["hip"] = ca.Function("hip", [q], [point(q, _HIP_COEFFS)], ["q"], ["p"])
    ke, pe = energy(q, dq, m)
    fns["energy"] = ca.Function("energy", [q, dq, m], [ke, pe], ["q", "dq", "m"], ["ke", "pe"])
    about = ca.SX.sym("about", 2)
    fns["angular_momentum"] = ca.Function(
        "angular_momentum",
        [q, dq, m, about],
        [angular_momentum(q, dq, m, about)],
        ["q", "dq", "m", "about"],
        ["H"],
    )
    return fns


_FNS = _build()
mass_matrix = _FNS["mass_matrix"]
bias = _FNS["bias"]
forward_dynamics = _FNS["forward_dynamics"]
normal_force_fn = _FNS["normal_force"]
impact_map = _FNS["impact"]
swing_foot = _FNS["swing_foot"]
hip_position = _FNS["hip"]
energy_fn = _FNS["energy"]
angular_momentum_fn = _FNS["angular_momentum"]


class NumpyModel:
    """numpy-callable convenience wrapper around the casadi Functions, for one mass set."""

    def __init__(self, masses):
        self.m = np.asarray(masses, dtype=float).reshape(5)
        self.M = float(self.m.sum())

    def D(self, q):
        return np.array(mass_matrix(q, self.m))

    def f(self, q, dq, u):
        return np.array(forward_dynamics(q, dq, u, self.m)).ravel()

    def normal_force(self, q, dq, u):
        return float(normal_force_fn(q, dq, u, self.m))

    def impact(self, q, dq):
        qp, dqp, F, v = impact_map(q, dq, self.m)
        return tuple(np.array(a).ravel() for a in (qp, dqp, F, v))

    def swing_foot(self, q):
        return np.array(swing_foot(q)).ravel()

    def hip(self, q):
        return np.array(hip_position(q)).ravel()

    def energy(self, q, dq):
        ke, pe = energy_fn(q, dq, self.m)
        return float(ke), float(pe)

    def angular_momentum(self, q, dq, about):
        return float(angular_momentum_fn(q, dq, self.m, about))
