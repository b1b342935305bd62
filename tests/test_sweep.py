"""Batched, sharded and resumable gait sweeps (jaxbiped.studies.sweep).

The batched and sharded checks run in a subprocess with two host devices
(XLA_FLAGS=--xla_force_host_platform_device_count=2); see scripts/sweep_worker.py.
They warm-start from a set-5 optimum: from a cold guess, round-off that
differs between batch layouts can steer the interior-point path to a
different local optimum (docs/results.md), which would test luck, not batching.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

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
    subprocess.run([sys.executable, str(WORKER), "batched", str(out)], env=_env(2), check=True,
                   timeout=1500)
    return json.loads(out.read_text())


def test_batched_sweep_matches_separate_solves(batched):
    """Each batched point solves its own problem: it converges to an optimum next
    to the one a separate `optimize` call reaches for that point, and nearer to
    it than to the other point's.

    Not asserted to round-off: the batched and the single program round
    differently, and from a warm start near a branch point the two paths can
    end at different nearby local optima (seen here: 0.7 % in COT, 0.03 rad in
    q; docs/design.md, "Sweeps"). `test_sharded_sweep_equals_unsharded`
    checks that the device layout of a batch changes nothing.
    """
    assert batched["base"]["status"] == "converged"
    rows, sep = batched["sharded"], batched["separate"]
    cot_sep = np.array([s["cot"] for s in sep])
    q_sep = np.array([s["q"] for s in sep])
    for i, row in enumerate(rows):
        assert row["converged"] and sep[i]["status"] == "converged"
        assert row["cot"] == pytest.approx(cot_sep[i], rel=0.02)
        gaps = np.abs(row["cot"] - cot_sep)
        assert gaps[i] < np.delete(gaps, i).min(), (row["cot"], cot_sep)
        assert np.max(np.abs(np.array(batched["sharded_q"][i]) - q_sep[i])) < 0.1


def test_sharded_sweep_equals_unsharded(batched):
    for a, b in zip(batched["sharded"], batched["single"]):
        assert a["status"] == b["status"] == "converged"
        assert a["cot"] == pytest.approx(b["cot"], rel=1e-8)
        assert a["max_violation"] < 1e-8 and b["max_violation"] < 1e-8


def test_failed_point_is_reported_not_dropped(batched):
    near, far = batched["capped"]
    assert near["converged"] and near["status"] == "converged"
    assert not far["converged"] and far["status"] == "max_iterations"
    assert far["max_violation"] > 1e-6  # its own, honest infeasibility


def test_killed_sweep_resumes_without_losing_points(tmp_path):
    out = tmp_path / "sweep"
    first = out / "points" / "00000.npz"
    proc = subprocess.Popen([sys.executable, str(WORKER), "resumable", str(out)],
                            env=_env(), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        t0 = time.time()
        while not first.exists():
            assert proc.poll() is None, "worker ended before writing a point"
            assert time.time() - t0 < 1200, "no point written"
            time.sleep(0.2)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    done_before = sorted(p.name for p in (out / "points").glob("*.npz"))
    assert done_before and len(done_before) < 3, done_before
    stamp = first.stat().st_mtime_ns
    masses = sweep_worker.RESUME
    res = sweep_gaits(masses, sweep_worker.SPEC, chunk=1, out_dir=out, progress=False)
    assert first.stat().st_mtime_ns == stamp  # the finished point was loaded, not redone
    assert sorted(p.name for p in (out / "points").glob("*.npz")) == [
        "00000.npz", "00001.npz", "00002.npz"]
    fresh = sweep_gaits(masses, sweep_worker.SPEC, chunk=1, progress=False)
    assert res.status == fresh.status
    np.testing.assert_allclose(res.cot, fresh.cot, rtol=1e-9)
    np.testing.assert_allclose(res.q, fresh.q, atol=1e-9)
    np.testing.assert_array_equal(res.iterations, fresh.iterations)


def test_bad_masses():
    with pytest.raises(ValueError, match="masses"):
        sweep_gaits(np.ones((2, 4)))
    with pytest.raises(ValueError, match="masses"):
        sweep_gaits(-np.ones((2, 5)))
