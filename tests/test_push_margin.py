"""Push margins: the bisection's bracket against plain walks, and bad input."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxbiped import model
from jaxbiped import simulate as sim
from jaxbiped.control import PFL, Reference
from jaxbiped.studies import push_margins

GAIT_FILE = Path(__file__).parent / "data" / "set5_gait.npz"
PARAMS = model.paper_params(5)
_D = np.load(GAIT_FILE)
T, Q, DQ, U = (np.asarray(_D[k]) for k in ("t", "q", "dq", "u"))
STEPS, RECOVER_TOL, WN = 6, 5e-2, 80.0


def test_bracket_holds_against_plain_walks():
    r = push_margins(
        PARAMS,
        T,
        Q,
        DQ,
        U,
        [WN],
        ("hip",),
        max_impulse=40.0,
        tol=1.0,
        steps=STEPS,
        recover_tol=RECOVER_TOL,
        warmup_steps=0,
    )
    assert r.margins.shape == r.lower.shape == r.upper.shape == (1, 1)
    assert bool(r.fixed_point_found[0])
    lo, hi = float(r.lower[0, 0]), float(r.upper[0, 0])
    assert not r.saturated[0, 0] and np.isfinite(hi)
    assert 0.0 <= lo < hi and hi - lo <= 1.0
    assert r.margins[0, 0] == lo

    # the plain walk, one impulse at a time, outside the vmapped bisection
    x_star = jnp.asarray(r.fixed_points[0])
    ctrl = PFL(Reference(t=jnp.asarray(T), q=Q, dq=DQ, u=U), WN)

    @jax.jit
    def walk(magnitude):
        push = sim.make_push("hip", magnitude=magnitude, time=jnp.asarray(0.1))
        return sim.walk(PARAMS, ctrl, x_star, T, STEPS, push=push, push_step=0)

    def recovered(magnitude):
        w = walk(jnp.asarray(magnitude))
        err = float(np.max(np.abs(np.asarray(w.x_plus[-1]) - np.asarray(x_star))))
        return not bool(np.any(w.fell)) and err < RECOVER_TOL

    assert recovered(lo)
    assert not recovered(hi)


@pytest.mark.parametrize(
    "change, field",
    [
        ({"gains": [0.0]}, "gains"),
        ({"gains": [np.inf]}, "gains"),
        ({"gains": []}, "gains"),
        ({"points": ("hip", "elbow")}, "points"),
        ({"max_impulse": 0.0}, "max_impulse"),
        ({"tol": -1.0}, "tol"),
        ({"steps": 0}, "steps"),
        ({"recover_tol": 0.0}, "recover_tol"),
        ({"push_time": 0.6}, "push_time"),
    ],
)
def test_bad_input_names_the_field(change, field):
    kw = {"gains": [WN], "points": ("hip",)} | change
    gains, points = kw.pop("gains"), kw.pop("points")
    with pytest.raises(ValueError, match=field):
        push_margins(PARAMS, T, Q, DQ, U, gains, points, **kw)
