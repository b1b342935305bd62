"""The filter and the acceptance test of a trial point (jaxbiped.nlp.ipm.filter)."""

import jax.numpy as jnp
import numpy as np
import pytest

from jaxbiped.nlp.ipm import filter as flt


def test_empty_filter_contains_nothing():
    f = flt.Filter.empty(4)
    assert not bool(f.contains(1e30, 1e30))
    assert int(f.count) == 0


def test_contains_is_dominance():
    f = flt.Filter.empty(4).add(1.0, 2.0)
    assert bool(f.contains(1.0, 2.0))  # the entry itself
    assert bool(f.contains(1.5, 3.0))  # worse in both
    assert not bool(f.contains(0.9, 3.0))  # better theta
    assert not bool(f.contains(2.0, 1.9))  # better phi


def test_ring_buffer_overwrites_the_oldest_entry():
    f = flt.Filter.empty(3)
    for k, (th, ph) in enumerate([(1.0, 10.0), (2.0, 5.0), (3.0, 1.0), (4.0, 0.5)]):
        f = f.add(th, ph)
        assert int(f.count) == k + 1
    assert not bool(f.contains(1.0, 10.0))  # (1, 10) was overwritten by (4, 0.5)
    assert bool(f.contains(2.0, 5.0)) and bool(f.contains(4.0, 0.5))


def test_reset_where():
    f = flt.Filter.empty(3).add(1.0, 1.0)
    assert bool(f.reset_where(jnp.asarray(False)).contains(1.0, 1.0))
    g = f.reset_where(jnp.asarray(True))
    assert not bool(g.contains(1.0, 1.0)) and int(g.count) == 0


def test_augmented_adds_the_margin_shifted_pair():
    g = flt.augmented(flt.Filter.empty(2), 1.0, 3.0)
    np.testing.assert_array_equal(g.theta[0], 1.0 - flt.GAMMA_THETA)
    np.testing.assert_array_equal(g.phi[0], 3.0 - flt.GAMMA_PHI)


def _accept(
    theta_t,
    phi_t,
    *,
    theta=1.0,
    phi=0.0,
    gd=-1.0,
    alpha=1.0,
    theta_min=1e-4,
    theta_max=1e4,
    finite=True,
    filt=None,
):
    filt = flt.Filter.empty(4) if filt is None else filt
    gd = jnp.asarray(gd)
    ok, f_type, armijo = flt.acceptable(
        filt,
        jnp.asarray(theta),
        phi,
        theta_t,
        phi_t,
        jnp.asarray(finite),
        alpha,
        gd,
        jnp.maximum(-gd, 1e-300),
        theta_min,
        theta_max,
    )
    return bool(ok), bool(f_type), bool(armijo)


def test_sufficient_decrease_of_theta_or_phi():
    # theta above theta_min: not f-type, so either decrease is enough
    assert _accept((1 - flt.GAMMA_THETA) * 1.0, 5.0)[0]
    assert _accept(1.5, -flt.GAMMA_PHI * 1.0)[0]
    ok, f_type, _ = _accept(1.0, 0.0)  # neither decreased
    assert not ok and not f_type


def test_f_type_step_needs_armijo():
    # theta <= theta_min and the switching condition holds: Armijo on phi decides
    th, a, gd = 1e-6, 1.0, -1.0
    armijo_phi = flt.ETA_PHI * a * gd
    ok, f_type, armijo = _accept(0.0, armijo_phi, theta=th, gd=gd)
    assert ok and f_type and armijo
    # theta fell to zero, but phi rose: rejected although theta decreased
    ok, f_type, armijo = _accept(0.0, 1e-3, theta=th, gd=gd)
    assert f_type and not armijo and not ok


def test_rejections():
    filt = flt.Filter.empty(4).add(0.5, -1.0)
    assert not _accept(0.6, -0.5, filt=filt)[0]  # dominated by the filter
    assert not _accept(2e4, -10.0, theta=3e4)[0]  # above theta_max
    assert not _accept(0.5, -1.0, finite=False)[0]  # non-finite trial


@pytest.mark.parametrize("theta", [0.0, 1e-8, 1e-3, 1.0])
@pytest.mark.parametrize("gd", [-10.0, -1e-3, 0.0, 1.0])
def test_minimum_step(theta, gd):
    gd, theta = jnp.asarray(gd), jnp.asarray(theta)
    amin = float(flt.minimum_step(gd, jnp.maximum(-gd, 1e-300), theta, 1e-4))
    if gd >= 0:
        assert amin == flt.GAMMA_ALPHA * flt.GAMMA_THETA
    else:
        assert 0.0 <= amin <= flt.GAMMA_ALPHA * flt.GAMMA_THETA
        if theta == 0.0:
            assert amin == 0.0  # a feasible point may take any step along descent
