"""lambda as a differentiable function of the gait: the reverse-mode gradient in
every knot value (q, dq, u) and in wn against central finite differences of
re-solved fixed points; the stability-constrained gait built on it; input checks.

One N = 12 gait (paper set 5, conftest's `set5_n12`) at wn = 100 rad/s, where
the nominal-orbit fixed point exists and the dominant eigenvalue is real and
simple (gap > 0.5).

The integrator runs at rtol = atol = 1e-11 here. The gradient is the exact
derivative of the discretised step at its step sizes; finite differences
also see the step sizes move. At the default 1e-9 the two differ in wn by
~8e-5 relative (the PFL's stiffness, hence the steps, scale with wn), a bias
that shrinks with the tolerance (~3e-6 at 1e-11); a 1e-4 check needs the
tighter tolerance.
"""

import numpy as np
import pytest

import jaxbiped as jb
from jaxbiped.simulate import SimOptions

pytestmark = pytest.mark.slow

WN = 100.0
OPTIONS = SimOptions(rtol=1e-11, atol=1e-11)

# Finite-difference steps. lambda is evaluated at a fixed point solved to a
# residual of 1e-10, so its noise is eps ~ 1e-10; central differences err by
# ~eps / h + h^2 |lambda'''| / 6. Along a direction with O(1) entries (rad,
# rad/s; 10 N m for torques) lambda moves by O(100) per unit step and
# lambda''' is O(1e4), which puts the best h near (eps / 1e4)^(1/3) ~ 2e-5;
# h = 1e-4 keeps both errors near or below 1e-5 relative. In wn, lambda
# varies on the scale of wn itself: h = 1e-4 wn.
H_DIR = 1e-4
H_WN = 1e-4 * WN
RTOL = 1e-4


@pytest.fixture(scope="module")
def case(set5_n12):
    sol = set5_n12
    n = sol.spec.knots
    gait = dict(t=np.asarray(sol.t), q=np.asarray(sol.q), dq=np.asarray(sol.dq))
    gait["u"] = np.asarray(sol.u)[:n]
    p = jb.paper_params(5)
    g = jb.codesign.lambda_and_gradient(p, wn=WN, **gait, options=OPTIONS)
    assert bool(g.converged)
    return p, gait, g


def _lam(p, gait, g, **change):
    lam, _, ok, _ = jb.codesign.gait_lambda(
        p, **(gait | {"wn": WN} | change), x_guess=g.fixed_point, options=OPTIONS
    )
    assert bool(ok)
    return float(lam)


def test_shapes_and_value(case):
    _, gait, g = case
    n = gait["u"].shape[0]
    assert g.dlam_dq.shape == g.dlam_ddq.shape == g.dcot_dq.shape == (n + 1, 5)
    assert g.dlam_du.shape == g.dcot_du.shape == (n, 4)
    assert g.dlam_dwn.shape == g.dcot_dwn.shape == ()
    ev = np.asarray(g.eigenvalues)
    assert float(g.gap) > 0.5, ev  # far from a crossing: the gradient formula applies
    assert abs(float(g.lam) - np.abs(ev).max()) < 1e-12 * np.abs(ev).max()
    for a in (g.dlam_dq, g.dlam_ddq, g.dlam_du, g.dcot_dq, g.dcot_ddq, g.dcot_du):
        assert np.all(np.isfinite(np.asarray(a)))


@pytest.mark.parametrize("seed", [0, 1])
def test_trajectory_gradient_matches_central_differences(case, seed):
    p, gait, g = case
    rng = np.random.default_rng(seed)
    d = {
        "q": rng.standard_normal(gait["q"].shape),
        "dq": rng.standard_normal(gait["dq"].shape),
        "u": 10.0 * rng.standard_normal(gait["u"].shape),
    }
    grad = {"q": g.dlam_dq, "dq": g.dlam_ddq, "u": g.dlam_du}
    slope = sum(float(np.sum(np.asarray(grad[k]) * d[k])) for k in d)
    plus = _lam(p, gait, g, **{k: gait[k] + H_DIR * d[k] for k in d})
    minus = _lam(p, gait, g, **{k: gait[k] - H_DIR * d[k] for k in d})
    fd = (plus - minus) / (2 * H_DIR)
    assert abs(fd) > 1.0  # a real slope
    assert abs(slope - fd) < RTOL * abs(fd), (slope, fd)


def test_wn_gradient_matches_central_differences(case):
    p, gait, g = case
    fd = (_lam(p, gait, g, wn=WN + H_WN) - _lam(p, gait, g, wn=WN - H_WN)) / (2 * H_WN)
    assert abs(fd) > 1e-3
    assert abs(float(g.dlam_dwn) - fd) < RTOL * abs(fd), (float(g.dlam_dwn), fd)


def test_bad_inputs_name_the_field():
    p = jb.paper_params(5)
    n = 4
    good = dict(
        t=np.linspace(0.0, 0.4, n + 1),
        q=np.zeros((n + 1, 5)),
        dq=np.zeros((n + 1, 5)),
        u=np.zeros((n, 4)),
        wn=50.0,
    )
    f = jb.codesign.lambda_and_gradient
    cases = [
        ({"q": np.zeros((n, 5))}, "q"),
        ({"dq": np.zeros((n + 1, 4))}, "dq"),
        ({"u": np.full((n, 4), np.nan)}, "u"),
        ({"wn": 0.0}, "wn"),
        ({"wn": np.inf}, "wn"),
        ({"t": good["t"][::-1]}, "t"),
        ({"t": np.zeros((2, n + 1))}, "t"),
    ]
    for change, field in cases:
        with pytest.raises(ValueError, match=f"^{field} "):
            f(p, **(good | change))
    with pytest.raises(ValueError, match="x_guess"):
        f(p, **good, x_guess=np.zeros(9))
    with pytest.raises(ValueError, match="params"):
        f(None, **good)
    with pytest.raises(ValueError, match="direct_max_steps"):
        f(p, **good, direct_max_steps=0)


def test_stability_constrained_gait_has_the_lambda_it_claims(case, set5_n12):
    """COT subject to lambda <= 0.8 lambda(COT optimum): the result is a
    converged NLP solution (every constraint, by its report) whose closed loop,
    re-measured by `jaxbiped.fixed_point` (stability.py's own Newton solve,
    not the one the constraint was linearised with), has lambda <= the bound."""
    import jax.numpy as jnp

    p, _, g = case
    lam_max = 0.8 * float(g.lam)
    # on a 12-interval grid the simulated step departs further from the
    # collocated one than at N = 60 (its fixed point's angles by up to 0.05 rad
    # from the gait's first posture, against 0.004): a wider own-orbit test
    stability = jb.Stability(lambda_max=lam_max, wn=WN, orbit_tol=0.1)
    r = jb.optimize_stable(p, set5_n12.spec, stability, set5_n12, sim_options=OPTIONS)
    assert r.converged, (r.status, r.history)
    sol = r.solution
    assert sol.converged and sol.report.max_violation <= 1e-8
    assert lam_max * (1 - 0.05) <= r.lam <= lam_max  # within the band below the bound
    assert len(r.history) >= 2 and r.history[0]["lambda"] == pytest.approx(float(g.lam))
    assert r.cot > set5_n12.cot  # stability paid for in COT, from this optimum
    n = sol.spec.knots
    ref = jb.Reference(t=jnp.asarray(sol.t), q=sol.q, dq=sol.dq, u=sol.u[:n])
    x0 = jnp.concatenate([jnp.asarray(sol.q[0]), jnp.asarray(sol.dq[0])])
    fp = jb.fixed_point(p, jb.PFL(ref, WN), x0, ref.t, options=OPTIONS)
    assert bool(fp.converged)
    assert float(fp.spectral_radius) <= lam_max * (1 + 1e-6)
    assert float(fp.spectral_radius) == pytest.approx(r.lam, rel=1e-5)


def test_stability_bad_input_names_the_field(capsys):
    for kw, field in [
        ({"lambda_max": 0.0}, "lambda_max"),
        ({"lambda_max": float("nan")}, "lambda_max"),
        ({"lambda_max": 0.5, "wn": (100.0, 60.0)}, "wn"),
        ({"lambda_max": 0.5, "wn": -5.0}, "wn"),
        ({"lambda_max": 0.5, "iterations": 0}, "iterations"),
    ]:
        with pytest.raises(ValueError, match=field):
            jb.Stability(**kw)
    from jaxbiped.cli import main

    base = ["optimize", "--set", "5", "--knots", "12"]
    for argv, field in [
        (["--lambda-max", "0"], "--lambda-max"),
        (["--lambda-max", "0.5", "--wn", "200"], "--wn"),
        (["--lambda-max", "0.5", "--wn", "60:100:10"], "--wn"),
        (["--lambda-max", "0.5", "--starts", "2"], "--starts"),
    ]:
        assert main(base + argv) == 2
        assert field in capsys.readouterr().err
