"""Push margins: the bisection's bracket against plain walks, and bad input."""

import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxbiped import cli, model
from jaxbiped import simulate as sim
from jaxbiped.control import PFL, Reference
from jaxbiped.studies import PushMargins, push_margins

GAIT_FILE = Path(__file__).parent / "data" / "set5_gait.npz"
PARAMS = model.paper_params(5)
_D = np.load(GAIT_FILE)
T, Q, DQ, U = (np.asarray(_D[k]) for k in ("t", "q", "dq", "u"))
STEPS, RECOVER_TOL, WN = 6, 5e-2, 80.0


@pytest.mark.slow  # compiles the Newton fixed point and the pushed walks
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
    assert r.evaluations == 1 + 6  # the push of 40 N s, then halvings to 40 / 2^6 <= 1 N s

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


@pytest.mark.slow  # the bracket test's programs (one gain at a time), in the same worker
def test_margins_on_an_executor_equal_each_gain_alone():
    """One task per gain, joined in the order given: each gain's margins as
    its own run here gives them."""
    from concurrent.futures import ThreadPoolExecutor

    # a coarser bracket than above: fewer walks, the same compiled programs
    kw = dict(max_impulse=40.0, tol=5.0, steps=STEPS, recover_tol=RECOVER_TOL, warmup_steps=0)
    gains = [WN, 100.0]
    alone = [push_margins(PARAMS, T, Q, DQ, U, [g], ("hip",), **kw) for g in gains]
    with ThreadPoolExecutor(2) as ex:
        r = push_margins(PARAMS, T, Q, DQ, U, gains, ("hip",), executor=ex, **kw)
    np.testing.assert_array_equal(r.gains, gains)
    for field in ("margins", "lower", "upper", "saturated", "fixed_point_found"):
        np.testing.assert_array_equal(
            getattr(r, field), np.concatenate([getattr(a, field) for a in alone]), err_msg=field
        )
    np.testing.assert_array_equal(r.fixed_points, np.concatenate([a.fixed_points for a in alone]))
    assert r.evaluations == max(a.evaluations for a in alone)
    assert r.rows() == [a.rows()[0] for a in alone]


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
        ({"warmup_steps": -1}, "warmup_steps"),
    ],
)
def test_bad_input_names_the_field(change, field):
    kw = {"gains": [WN], "points": ("hip",)} | change
    gains, points = kw.pop("gains"), kw.pop("points")
    with pytest.raises(ValueError, match=field):
        push_margins(PARAMS, T, Q, DQ, U, gains, points, **kw)


@pytest.mark.parametrize(
    "flag, value",
    [
        ("--max-impulse", "0"),
        ("--margin-tol", "nan"),
        ("--margin-steps", "0"),
        ("--push-time", "-0.1"),
        ("--recover-tol", "-1"),
    ],
)
def test_cli_rejects_bad_margin_options_before_simulating(capsys, flag, value):
    argv = ["stability", "--gait", str(GAIT_FILE), "--wn", "80", "--push-margin", flag, value]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert flag in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def _margins(found, saturated):
    G = len(found)
    lower = np.where(saturated, 40.0, 3.5)
    return PushMargins(
        gains=np.array([60.0, 80.0])[:G],
        points=("hip", "torso"),
        margins=np.where(np.asarray(found)[:, None], lower, 0.0),
        lower=np.where(np.asarray(found)[:, None], lower, np.nan),
        upper=np.where(np.asarray(found)[:, None], np.where(saturated, np.inf, 3.75), np.nan),
        saturated=np.asarray(saturated),
        fixed_point_found=np.asarray(found),
        fixed_points=np.zeros((G, 10)),
        spectral_radius=np.full(G, 0.8),
        max_impulse=40.0,
        tol=0.25,
        steps=20,
        recover_tol=1e-3,
        push_time=0.1,
        evaluations=9,
    ).rows()


def test_rows_are_json_ready_and_mark_saturation_and_missing_orbits():
    rows = _margins([True, False], [[True, False], [False, False]])
    json.dumps(rows, allow_nan=False)  # no inf or NaN: brackets open at an end are null
    assert rows[0]["push_hip_saturated"] and rows[0]["push_hip_bracket"] == [40.0, None]
    assert rows[0]["push_torso_bracket"] == [3.5, 3.75]
    assert not rows[1]["fixed_point_found"] and rows[1]["push_hip_margin"] == 0.0
    assert rows[1]["push_hip_bracket"] == [None, None]
