"""Poincare map, its Jacobian (autodiff vs finite differences vs saltation), LQR."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxbiped import model
from jaxbiped import simulate as sim
from jaxbiped import stability as st
from jaxbiped.control import PFL, TVLQR, Reference
from jaxbiped.io import load_trajectory

pytestmark = pytest.mark.slow

PARAMS = model.paper_params(5)
GAIT = load_trajectory(Path(__file__).parent / "data" / "set5_gait.npz")
TK = jnp.linspace(0.0, 0.6, 61)
REF = Reference(t=TK, q=GAIT.q, dq=GAIT.dq, u=GAIT.u)
X0 = jnp.concatenate([jnp.asarray(GAIT.q[0]), jnp.asarray(GAIT.dq[0])])
TIGHT = sim.SimOptions(rtol=1e-12, atol=1e-12)


def test_poincare_jacobian_autodiff_vs_finite_differences_and_saltation():
    ctrl = PFL(REF, wn=80.0)
    P = jax.jit(lambda x: st.poincare_map(PARAMS, ctrl, x, TK, TIGHT))
    J_ad = np.asarray(
        jax.jit(jax.jacfwd(lambda x: st.poincare_map(PARAMS, ctrl, x, TK, TIGHT)))(X0)
    )
    eps = 1e-5
    J_fd = np.stack(
        [
            (np.asarray(P(X0 + eps * e)) - np.asarray(P(X0 - eps * e))) / (2 * eps)
            for e in np.eye(10)
        ],
        axis=1,
    )
    scale = np.abs(J_fd).max()
    assert scale > 1.0, "the map is not trivial"
    np.testing.assert_allclose(J_ad, J_fd, atol=1e-5 * scale)
    J_salt = np.asarray(jax.jit(lambda x: st.saltation_jacobian(PARAMS, ctrl, x, TK, TIGHT))(X0))
    np.testing.assert_allclose(J_ad, J_salt, atol=1e-7 * scale)


def test_tvlqr_runs_and_reports():
    ctrl = TVLQR.build(REF, PARAMS)
    res = jax.jit(lambda x: sim.walk(PARAMS, ctrl, x, TK, 3))(X0)
    assert np.asarray(res.fell).shape == (3,)
    # the first step starts on the nominal orbit: it touches down near T and near d
    assert bool(res.touchdown[0])
    assert abs(float(res.step_length[0]) - 0.6) < 0.05
