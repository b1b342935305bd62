"""The multi-start search: the start family, the grouping into optima, the closed loop of each."""

import dataclasses
import json

import numpy as np
import pytest
from conftest import SET5_N12_SPEC

import jaxbiped
from jaxbiped import model
from jaxbiped.gait import (
    StartRanges,
    default_guess,
    distinct_optima,
    gait_traits,
    multistart,
    solver_options,
    start_family,
)
from jaxbiped.gait.starts import start_shape

P5 = model.paper_params(5)


@pytest.fixture(scope="module")
def two_starts():
    """Set 5 at N = 12 from the first two starts of the family (loop)."""
    return multistart(P5, SET5_N12_SPEC, starts=2, seed=0)


def test_one_start_is_optimize(set5_n12):
    r = multistart(P5, SET5_N12_SPEC, starts=1)
    s = r.solutions[0]
    assert r.mode == "loop"
    assert s.iterations == set5_n12.iterations
    np.testing.assert_array_equal(s.q, set5_n12.q)
    np.testing.assert_array_equal(s.u, set5_n12.u)
    assert r.best.solution.cot == set5_n12.cot


def test_start_family_reproducible_and_spread():
    a = start_family(P5, SET5_N12_SPEC, 6, seed=3)
    b = start_family(P5, SET5_N12_SPEC, 6, seed=3)
    c = start_family(P5, SET5_N12_SPEC, 6, seed=4)
    prefix = start_family(P5, SET5_N12_SPEC, 3, seed=3)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.q, y.q)
        np.testing.assert_array_equal(x.dq, y.dq)
    for x, y in zip(prefix, a, strict=False):  # start i does not depend on K
        np.testing.assert_array_equal(x.q, y.q)
    np.testing.assert_array_equal(a[0].q, default_guess(P5, SET5_N12_SPEC).q)
    np.testing.assert_array_equal(a[0].q, c[0].q)
    assert all(not np.allclose(x.q, y.q) for x, y in zip(a[1:], c[1:], strict=True))
    # the shape parameters stay in their ranges and differ between starts
    R = StartRanges()
    shapes = [start_shape(i, 3, R) for i in range(1, 6)]
    for name in ("knee", "lift", "apex", "lean", "pace"):
        vals = [s[name] for s in shapes]
        lo, hi = getattr(R, name)
        assert all(lo <= v <= hi for v in vals), name
        assert len(set(np.round(vals, 9))) == len(vals), name


def test_start_family_geometry():
    """Every start has both feet on the ground at the ends of the step, one stride apart,
    and velocities that are the time derivative of the joint paths."""
    spec = SET5_N12_SPEC
    dt = float(spec.duration) / spec.knots
    for g in start_family(P5, spec, 5, seed=1):
        q, dq = np.asarray(g.q), np.asarray(g.dq)
        start = np.asarray(model.swing_foot_position(q[0], P5))
        end = np.asarray(model.swing_foot_position(q[-1], P5))
        np.testing.assert_allclose(start, [-float(spec.stride), 0.0], atol=0.02)
        np.testing.assert_allclose(end, [float(spec.stride), 0.0], atol=0.02)
        # trapezoid check of dq against the knot angles: O(dt^2) agreement
        np.testing.assert_allclose(np.diff(q, axis=0), dt * (dq[1:] + dq[:-1]) / 2, atol=0.02)


def test_bad_arguments():
    with pytest.raises(ValueError, match="starts"):
        start_family(P5, SET5_N12_SPEC, 0)
    with pytest.raises(ValueError, match="seed"):
        start_family(P5, SET5_N12_SPEC, 2, seed=-1)
    with pytest.raises(ValueError, match="mode"):
        multistart(P5, SET5_N12_SPEC, starts=1, mode="fast")
    with pytest.raises(ValueError, match="distance_tol"):
        multistart(P5, SET5_N12_SPEC, starts=1, distance_tol=float("nan"))
    with pytest.raises(ValueError, match="StartRanges.knee"):
        StartRanges(knee=(1.0, 0.0))


def test_distinct_optima_groups(set5_n12):
    s = set5_n12
    same = dataclasses.replace(s, q=s.q + 1e-6, cot=s.cot * (1 + 1e-6))
    other = dataclasses.replace(s, q=s.q + 0.1, cot=s.cot * 1.2)
    turned = dataclasses.replace(s, q=s.q + np.array([0, 0, 0, 0, 2 * np.pi]))
    sols = [other, s, same, turned]
    opt = distinct_optima(sols, np.ones(4, bool))
    assert [o.starts for o in opt] in ([(1, 2), (3,), (0,)], [(3,), (1, 2), (0,)])
    assert opt[-1].starts == (0,)  # highest COT last
    merged = next(o for o in opt if len(o.starts) == 2)
    assert merged.solution is (s if s.cot <= same.cot else same)
    assert next(o for o in opt if o.starts == (3,)).traits.torso_turns == 1
    # a start that is not accepted is never an optimum
    assert all(2 not in o.starts for o in distinct_optima(sols, np.array([1, 1, 0, 1], bool)))


def test_traits_of_a_known_gait(set5_n12):
    t = gait_traits(set5_n12)
    q = np.asarray(set5_n12.q)
    assert t.knee_max == pytest.approx(float(q[:, 2:4].max()))
    assert t.hyperextended == (t.knee_max > 1e-3)
    assert t.torso_turns == 0
    assert t.direction == "forward"
    assert t.peak_torque == pytest.approx(float(np.abs(set5_n12.u).max()))


def test_failed_start_is_kept_and_named():
    opts = solver_options(SET5_N12_SPEC, max_iter=3)
    r = multistart(P5, SET5_N12_SPEC, starts=2, options=opts)
    assert len(r.solutions) == 2 and not r.accepted.any() and r.optima == ()
    rows = r.per_start()
    assert [row["status"] for row in rows] == [s.status for s in r.solutions]
    assert all(row["status"] != "converged" and row["optimum"] is None for row in rows)


def test_two_starts(two_starts):
    r = two_starts
    assert r.starts == 2
    assert r.accepted.all(), [s.message() for s in r.solutions]
    assert all(s.report.max_violation <= 1e-8 for s in r.solutions)
    assert sorted(i for o in r.optima for i in o.starts) == [0, 1]
    assert [o.cot for o in r.optima] == sorted(o.cot for o in r.optima)


def test_starts_on_an_executor_equal_the_loop(two_starts):
    """Each start as a task (its solution pickled back, as from another process)
    gives the loop's solutions bit for bit. A thread pool runs the tasks here,
    through the one compiled program; `local_pool` runs the same tasks in
    spawned processes."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(1) as ex:
        r = multistart(P5, SET5_N12_SPEC, starts=2, seed=0, executor=ex)
    assert r.mode == "executor"
    for a, b in zip(r.solutions, two_starts.solutions, strict=True):
        assert a.status == b.status and a.iterations == b.iterations
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.u, b.u)
    assert [o.starts for o in r.optima] == [o.starts for o in two_starts.optima]
    with pytest.raises(ValueError, match="executor"):
        multistart(P5, SET5_N12_SPEC, starts=2, executor="pool")
    with (
        ThreadPoolExecutor(1) as ex,
        pytest.raises(ValueError, match="mode must be 'auto' or 'loop' with an executor"),
    ):
        multistart(P5, SET5_N12_SPEC, starts=2, mode="batch", executor=ex)


def test_assessment_and_choice(two_starts):
    """The assessment's per-gain numbers are the closed-loop rows' (lambda only on a
    fixed point that was found), and `choose` takes the lowest-COT stable optimum."""
    from jaxbiped.studies.optima import assess_optima, choose

    # the CLI test below uses the same closed-loop settings: one compilation for both
    ass = assess_optima(two_starts, (70.0, 90.0), walk_steps=2, push_steps=3)
    assert [a.rank for a in ass] == [o.rank for o in two_starts.optima]
    spec = two_starts.spec
    for a in ass:
        found = np.array([r["fixed_point_found"] for r in a.rows])
        lam = np.array([r["lambda"] for r in a.rows])
        np.testing.assert_array_equal(np.isfinite(a.lam), found)
        np.testing.assert_array_equal(a.lam[found], lam[found])
        # the gait's own orbit: its stride and duration to 2 %
        own = found & np.array(
            [
                abs(r["step_length_m"] - spec.stride) <= 0.02 * spec.stride
                and abs(r["step_duration_s"] - spec.duration) <= 0.02 * spec.duration
                for r in a.rows
            ]
        )
        assert a.on_orbit.tolist() == own.tolist()
        length = np.array([r["step_length_m"] for r in a.rows])
        np.testing.assert_array_equal(a.step_length[found], length[found])
        assert np.isnan(a.step_length[~found]).all()
        assert a.walks.tolist() == [not r["walk_from_nominal_fell"] for r in a.rows]
        for p, rec in a.recovered.items():
            assert rec.tolist() == [
                f and r[f"push_{p}_recovered"] for f, r in zip(own, a.rows, strict=True)
            ]
        assert a.walks_stably == bool(np.any(own & (lam < 1)))
    chosen, rule = choose(two_starts, ass)
    stable = [a.walks_stably for a in ass]
    if any(stable):
        assert chosen.rank == stable.index(True) and "walks stably" in rule
    else:
        assert chosen.rank == 0 and "none walks stably" in rule


def test_vectorized_closed_loop_matches_the_loop(two_starts):
    """`gain_study_many` vmapped over the gaits (the accelerator path, G padded to a
    power of two) gives each gait's own `gain_study` to round-off, and on an
    executor exactly."""
    from jaxbiped.studies.closed_loop import gain_study_many

    sols = list(two_starts.solutions) + [two_starts.solutions[0]]  # G = 3, padded to 4
    gains = [70.0, 90.0]
    args = (P5, sols[0].t, [s.q for s in sols], [s.dq for s in sols], [s.u for s in sols], gains)
    kw = dict(warmup_steps=2, push_steps=3)  # the loop shares the assessment test's program
    vec = gain_study_many(*args, vectorize=True, **kw)
    loop = gain_study_many(*args, vectorize=False, **kw)
    assert len(vec) == len(loop) == 3
    for rows_a, rows_b in zip(vec, loop, strict=True):
        for a, b in zip(rows_a, rows_b, strict=True):
            assert a["fixed_point_found"] == b["fixed_point_found"]
            assert a["walk_from_nominal_fell"] == b["walk_from_nominal_fell"]
            if b["fixed_point_found"]:
                assert a["lambda"] == pytest.approx(b["lambda"], rel=1e-6)
                assert a["cot_sim"] == pytest.approx(b["cot_sim"], rel=1e-6)
    # each gait a task on an executor (pickled back): the loop's rows exactly
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(2) as ex:
        tasks = gain_study_many(*args, executor=ex, **kw)
        with pytest.raises(ValueError, match="vectorize or executor"):
            gain_study_many(*args, executor=ex, vectorize=True, **kw)
    assert json.dumps(tasks) == json.dumps(loop)


def test_cli_starts(tmp_path, capsys):
    from jaxbiped.cli import main

    out = tmp_path / "ms"
    code = main(
        [
            "optimize",
            "--knots",
            "12",
            "--starts",
            "2",
            "--wn",
            "70:90:20",
            "--out",
            str(out),
            "--json",
        ]
        + ["--walk-steps", "2", "--push-steps", "3"]
        + ["--no-figures"]
    )
    summary = json.loads(capsys.readouterr().out)
    assert code == (0 if summary["chosen"] is not None else 1)
    assert len(summary["per_start"]) == 2
    saved = json.loads((out / "optima.json").read_text())
    assert saved["rule"] == summary["rule"]
    for rec in summary["optima"]:
        assert (out / "optima" / f"{rec['rank']}.npz").exists()
    if summary["chosen"] is not None:
        with (
            np.load(out / "gait.npz") as g,
            np.load(out / "optima" / f"{summary['chosen']}.npz") as c,
        ):
            np.testing.assert_array_equal(g["q"], c["q"])


def test_cli_starts_bad_input(capsys):
    from jaxbiped.cli import main

    assert main(["optimize", "--knots", "12", "--starts", "0"]) == 2
    assert "--starts" in capsys.readouterr().err
    assert main(["optimize", "--knots", "12", "--starts", "2", "--wn", "0:10:-1"]) == 2
    assert main(["optimize", "--knots", "12", "--starts", "2", "--walk-steps", "0"]) == 2
    assert "--walk-steps" in capsys.readouterr().err
    assert main(["optimize", "--knots", "12", "--workers", "2"]) == 2
    assert "need --starts" in capsys.readouterr().err
    assert main(["optimize", "--knots", "12", "--starts", "2", "--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err


def test_exported():
    assert jaxbiped.gait.multistart is multistart and jaxbiped.multistart is multistart
