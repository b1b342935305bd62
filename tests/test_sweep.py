"""Batched, sharded and resumable gait sweeps (jaxbiped.studies.sweep).

The batched and sharded checks run in a subprocess with two host devices
(XLA_FLAGS=--xla_force_host_platform_device_count=2); see scripts/sweep_worker.py.
They warm-start from a set-5 optimum: from a cold guess, round-off that
differs between batch layouts can steer the interior-point path to a
different local optimum (docs/results.md), which would test luck, not batching.
"""

import json
import os
import subprocess
import sys
import types
from pathlib import Path

import jax
import numpy as np
import pytest
from helpers import median_gap, run_until_killed

from jaxbiped.studies.sweep import sweep_gaits

WORKER = Path(__file__).parent / "scripts" / "sweep_worker.py"
sys.path.insert(0, str(WORKER.parent))
import sweep_worker  # noqa: E402


def _env(devices=None):
    env = dict(os.environ)
    if devices:
        env["XLA_FLAGS"] = f"--xla_force_host_platform_device_count={devices}"
    return env


@pytest.fixture(scope="module")
def batched(tmp_path_factory):
    out = tmp_path_factory.mktemp("batched") / "out.json"
    subprocess.run(
        [sys.executable, str(WORKER), "batched", str(out)], env=_env(2), check=True, timeout=1500
    )
    return json.loads(out.read_text())


def test_batched_sweep_solves_each_points_own_problem(batched):
    """Each batched point converges to a solution of its own problem: its
    trajectory meets every constraint under its own masses (to the solver's
    feasibility tolerance) and violates them under the other point's.

    Not compared with a separate `optimize` call of the same schedule: the
    batched and the single program round differently, and from the same warm
    start the two paths can end at different local optima (seen here: 0.7 %
    apart in COT in one run; 22 % and 0.63 rad in q in another, while the
    other point agreed to 1e-10; docs/solver.md, "Batches under vmap").
    `test_sharded_sweep_equals_unsharded` checks that the device layout of a
    batch changes nothing.
    """
    assert batched["base"]["status"] == "converged"
    for i, row in enumerate(batched["sharded"]):
        assert row["converged"], row
        assert batched["violation_own"][i] < 1e-8, batched["violation_own"]
        assert batched["violation_other"][i] > 1e-4, batched["violation_other"]
    # the separate solves are reported as a reference, not required to match
    assert all(s["status"] == "converged" for s in batched["separate"])


def test_sharded_sweep_equals_unsharded(batched):
    for a, b in zip(batched["sharded"], batched["single"], strict=True):
        assert a["status"] == b["status"] == "converged"
        assert a["cot"] == pytest.approx(b["cot"], rel=1e-8)
        assert a["max_violation"] < 1e-8 and b["max_violation"] < 1e-8


def test_unbatched_per_device_sweep_equals_separate_solves(batched):
    """With one point per device the sweep runs the unbatched solve on each
    device (shard_map), the same program as `optimize`: same path, same
    optimum as the separate solves of the same schedule."""
    for a, s in zip(batched["per_device"], batched["separate"], strict=True):
        assert a["status"] == s["status"] == "converged"
        assert a["iterations"] == s["iterations"]
        assert a["cot"] == pytest.approx(s["cot"], rel=1e-10)


def test_failed_point_is_reported_not_dropped(batched):
    near, far = batched["capped"]
    assert near["converged"] and near["status"] == "converged"
    assert not far["converged"] and far["status"] == "max_iterations"
    assert far["max_violation"] > 1e-6  # its own, honest infeasibility


def test_fallback_keeps_converged_results_and_counts_attempts(batched):
    """With a fallback barrier, set 5, converged in the first run, keeps its
    result and its count of one run, while the far point, capped at 3
    iterations, is reported failed after both runs, with the iterations of
    both. (That the converged point is parked rather than rerun changes only
    the time, which this does not see.)"""
    (near1, far1), (near2, far2) = batched["parked"]
    assert near1["converged"] and near1["attempts"] == 1
    assert near2 == near1
    assert batched["parked_q"][0][0] == batched["parked_q"][1][0]
    assert not far1["converged"] and far1["attempts"] == 1 and far1["iterations"] == 3
    assert not far2["converged"] and far2["status"] == "max_iterations"
    assert far2["attempts"] == 2 and far2["iterations"] == 6


def test_fallback_parks_converged_points_at_their_optimum(batched):
    """In the fallback run of a one-stage schedule, the point that converged
    in the first run starts at its own optimum with the first run's barrier
    and stops at once, while the failed point restarts from the warm start
    with the fallback barrier. (Rerunning it instead would give the same
    result, only later: this checks the mechanism, from the recorded calls.)
    The converged point is set 5, warm-started from its own optimum, so it
    starts from the same point either way; its barrier tells the two apart
    (a rerun would take the fallback's 1e-4)."""
    first, fallback = batched["parked_runs"]
    assert first["converged"] == [True, False] and first["starts_at_init"] == [True, True]
    assert first["mu"] == [1e-8, 1e-8]
    assert fallback["mu"] == [1e-8, 1e-4]
    assert fallback["starts_at_previous_x"][0] and fallback["starts_at_init"][1]
    assert fallback["converged"][0] and fallback["iterations"][0] <= 1


def _run_worker(out, env, kill_after=None):
    """The resumable sweep in a subprocess; with `kill_after` (s), SIGKILLed
    that long after its first new point file. Returns whether it was killed."""
    cmd = [sys.executable, str(WORKER), "resumable", str(out)]
    return run_until_killed(cmd, env, out / "points", "*.npz", kill_after)


def test_killed_sweep_resumes_without_losing_points(tmp_path):
    """A sweep killed (SIGKILL) at seeded random moments, several times, and
    resumed each time: every finished point survives as written, none is
    computed twice, and the final results equal an uninterrupted run's (in a
    subprocess too: the same program, so bit for bit)."""
    # the suite's persistent compilation cache (conftest.py): a restarted
    # worker loads the solve instead of compiling it again
    env = _env()
    whole = tmp_path / "whole"
    _run_worker(whole, env)
    # kill at a random moment between one point and the next, as this machine
    # runs them: a fixed span of seconds would often outlast the whole sweep
    # on a fast machine (one kill) and never reach a write on a slow one
    gap = median_gap((whole / "points").glob("*.npz"))
    out = tmp_path / "killed"
    rng = np.random.default_rng(7)
    stamps: dict = {}
    kills = 0
    for _ in range(5):
        killed = _run_worker(out, env, kill_after=float(rng.uniform(0.0, gap)))
        for f in (out / "points").glob("*.npz"):
            stamp = f.stat().st_mtime_ns
            assert stamps.setdefault(f.name, stamp) == stamp, f"{f.name} was computed twice"
        kills += killed
        if not killed:
            break
    else:
        _run_worker(out, env)
    assert kills >= 2, kills
    n = len(sweep_worker.RESUME)
    names = sorted(p.name for p in (out / "points").glob("*.npz"))
    assert names == [f"{i:05d}.npz" for i in range(n)]
    for f in (out / "points").glob("*.npz"):
        assert f.stat().st_mtime_ns == stamps[f.name]
    for i in range(n):
        with (
            np.load(out / "points" / f"{i:05d}.npz") as a,
            np.load(whole / "points" / f"{i:05d}.npz") as b,
        ):
            assert str(a["status"]) == str(b["status"])
            for k in ("cot", "q", "dq", "u"):
                np.testing.assert_array_equal(a[k], b[k])
    # a rerun in this process loads every point and solves none
    res = sweep_gaits(sweep_worker.RESUME, sweep_worker.SPEC, chunk=1, out_dir=out, progress=False)
    assert [f.stat().st_mtime_ns for f in sorted((out / "points").glob("*.npz"))] == [
        stamps[f"{i:05d}.npz"] for i in range(n)
    ]
    with np.load(out / "points" / "00000.npz") as a:
        np.testing.assert_array_equal(res.q[0], a["q"])


def test_bad_masses():
    with pytest.raises(ValueError, match="masses"):
        sweep_gaits(np.ones((2, 4)))
    with pytest.raises(ValueError, match="masses"):
        sweep_gaits(-np.ones((2, 5)))


@pytest.mark.parametrize(
    "kw, msg",
    [
        (dict(chunk=2, vectorize=False), "one point per device"),
        (dict(vectorize="no"), "vectorize must be"),
    ],
)
def test_bad_vectorize_raises(kw, msg):
    if len(jax.devices()) != 1:
        pytest.skip("written for one device")
    with pytest.raises(ValueError, match=msg):
        sweep_gaits(sweep_worker.RESUME, sweep_worker.SPEC, progress=False, **kw)


def test_per_device_path_solves_unbatched(monkeypatch):
    """`_batched_solve` with a mesh traces the stage solve outside `vmap`
    (so its loops and conditionals stay unbatched); without one, under it.
    Traced only (`eval_shape`), not compiled."""
    import jax.numpy as jnp
    from jax.sharding import Mesh

    import jaxbiped as jb
    from jaxbiped.gait import transcription as tr
    from jaxbiped.gait.optimize import neutral_multipliers, solver_options
    from jaxbiped.studies import sweep as sw

    spec, p = sweep_worker.SPEC, jb.from_masses(sweep_worker.SET5)
    one = lambda t: jax.tree_util.tree_map(lambda a: jnp.asarray(a)[None], t)  # noqa: E731
    args = (
        one(p),
        one(tr.flatten(jb.default_guess(p, spec))),
        jnp.array([1.0, 0.0, 0.01]),
        one(neutral_multipliers(p, spec)),
        jnp.array([1e-4]),
        jnp.array([1e-2]),
    )  # barrier and push: one per point
    seen, real = [], sw.solve_stage

    def spy(*a, **k):
        seen.append(jax.extend.core.unsafe_am_i_under_a_vmap_DO_NOT_USE())
        return real(*a, **k)

    monkeypatch.setattr(sw, "solve_stage", spy)
    mesh = Mesh(np.array(jax.devices()[:1]), ("points",))
    for m, batched in ((mesh, False), (None, True)):
        seen.clear()
        jax.eval_shape(sw._batched_solve(spec, solver_options(spec), m), *args)
        assert seen == [batched]


def test_progress_bar_leaves_compile_time_out_of_time_left(monkeypatch, capsys):
    """The first chunk's compile (tens of seconds) is shown as such and does
    not inflate the estimate of the time left. A fake clock (the sweep's and
    tqdm's), no solve."""
    import tqdm.std

    from jaxbiped.studies import sweep as sw

    now = [0.0]
    monkeypatch.setattr(sw, "time", types.SimpleNamespace(perf_counter=lambda: now[0]))
    monkeypatch.setattr(tqdm.std, "time", lambda: now[0])
    bar = sw._Progress(4)  # t = 0
    with bar.compiling():  # compiles from t = 0 to 10
        assert "compiling" in capsys.readouterr().err
        now[0] = 10.0
    now[0] = 12.0
    bar.update(2, 1)  # two points solved in the next 2 s, one of them failed
    line = capsys.readouterr().err.split("\r")[-1]
    assert "2/4 points" in line and "1 failed" in line and "compiled in 10 s" in line, line
    # 2 s of solving for 2 points: 2 s left for the other two (not 12 s)
    assert "00:02 solving, 00:02 left" in line, line
    bar.close()
