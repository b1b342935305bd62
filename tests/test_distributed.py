"""Independent tasks on executors (jaxbiped.distributed) and sweeps on them.

The cluster tests use a real Dask LocalCluster of two worker processes,
shared by the tests of this file so that its workers compile the N = 12
stage solve once (or load it from the persistent cache of conftest.py).
A kill, by SIGKILL, hits a worker while it solves; the file watcher below
sees every version of every point file, so "written once" is checked, not
assumed.
"""

import concurrent.futures as cf
import json
import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import jax
import numpy as np
import pytest

import jaxbiped as jb
from jaxbiped import distributed as dist
from jaxbiped.model import PAPER_MASS_SETS
from jaxbiped.studies.sweep import sweep_gaits

sys.path.insert(0, str(Path(__file__).parent / "scripts"))
import distributed_tasks as tasks  # noqa: E402  (the workers import it by name too)
from conftest import SET5_N12_SPEC as SPEC  # noqa: E402

SET5 = np.array(PAPER_MASS_SETS[5], float)
# torso mass moved into the femurs and tibias and back: neighbours of set 5
NEAR = np.array(
    [SET5 + [0.3, 0, 0, 0.3, -0.6], SET5 + [-0.3, 0, 0, -0.3, 0.6], SET5 + [0, 0.4, 0.4, 0, -0.8]]
)
SETS = np.array([PAPER_MASS_SETS[s] for s in (1, 2, 3, 4, 5)], float)


class Writes:
    """Watches the ``.npz`` files of a folder from a thread and records every
    version of each it sees (inode, mtime): a file replaced again shows two."""

    def __init__(self, folder: Path):
        self.folder, self.versions, self._stop = folder, {}, threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def poll(self):
        for p in self.folder.glob("*.npz") if self.folder.exists() else ():
            try:
                st = p.stat()
            except FileNotFoundError:
                continue
            self.versions.setdefault(p.name, set()).add((st.st_ino, st.st_mtime_ns))

    def _run(self):
        while not self._stop.is_set():
            self.poll()
            time.sleep(0.02)

    def stop(self):
        self._stop.set()
        self._thread.join()
        self.poll()
        return self.versions


def _wait_for(cond, timeout, what):
    t0 = time.time()
    while not cond():
        assert time.time() - t0 < timeout, f"timed out waiting for {what}"
        time.sleep(0.05)


# ---- run_tasks: in this process and on a local pool ----


def test_run_tasks_in_process_stores_and_resumes(tmp_path):
    ts = [{"x": x} for x in range(4)]
    first = dist.run_tasks(tasks.square, ts, store=tmp_path, progress=False)
    assert [r["y"] for r in first.results] == [0, 1, 4, 9] and not first.errors
    assert not first.loaded.any()
    assert sorted(p.name for p in tmp_path.glob("*.npz")) == [f"{i:05d}.npz" for i in range(4)]
    # a rerun loads every result; a changed task (another key) is run again
    ts[2] = {"x": 5}
    again = dist.run_tasks(tasks.square, ts, store=tmp_path, progress=False)
    assert again.loaded.tolist() == [True, True, False, True]
    assert [r["y"] for r in again.results] == [0, 1, 25, 9]
    assert again.results[0] == first.results[0]  # loaded as it was returned


def test_run_tasks_reports_a_raising_task_and_runs_the_others(tmp_path):
    ts = [{"x": 1}, {"x": 2, "fail": True}, {"x": 3}]
    run = dist.run_tasks(tasks.square, ts, store=tmp_path, progress=False)
    assert run.failed == [1] and run.results[1] is None
    assert run.errors[1] == "ValueError: task 2 fails on purpose"
    assert [run.results[i]["y"] for i in (0, 2)] == [1, 9]
    assert not (tmp_path / "00001.npz").exists()  # a failure is not stored: a rerun tries again


def test_run_tasks_bad_input(tmp_path):
    with pytest.raises(ValueError, match="fn must be callable"):
        dist.run_tasks(3, [1])
    with pytest.raises(ValueError, match="keys"):
        dist.run_tasks(tasks.square, [{"x": 1}], keys=["a", "b"])
    with pytest.raises(ValueError, match="executor"):
        dist.run_tasks(tasks.square, [{"x": 1}], executor="dask")
    run = dist.run_tasks(tasks.no_dict, [1], progress=False)
    assert "must be a dict" in run.errors[0]
    with pytest.raises(ValueError, match="workers"):
        dist.local_pool(0)


def test_missing_dask_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    with pytest.raises(ImportError, match=r"jaxbiped\[distributed\]"):
        with dist.dask_executor(workers=1):
            pass


def test_local_pool_runs_tasks_in_worker_processes():
    ts = [{"x": x, "fail": x == 3} for x in range(6)]
    with dist.local_pool(2) as pool:
        run = dist.run_tasks(tasks.square, ts, executor=pool, progress=False)
    assert run.failed == [3] and "fails on purpose" in run.errors[3]
    assert [run.results[i]["y"] for i in (0, 1, 2, 4, 5)] == [0, 1, 4, 16, 25]
    pids = {run.results[i]["pid"] for i in (0, 1, 2, 4, 5)}
    assert os.getpid() not in pids


def test_map_calls_keeps_order_stores_and_names_failures(tmp_path):
    assert dist.map_calls(tasks.power, [(2,), (3,)], {"p": 3}, progress=False) == [
        (8, os.getpid()),
        (27, os.getpid()),
    ]
    # the calls that finished are stored; the same calls again load them (their
    # files are not written again) and run only the one that failed
    done = None
    for _ in range(2):
        with pytest.raises(RuntimeError, match=r"power failed on the executor: call 1: ValueError"):
            dist.map_calls(
                tasks.power,
                [(1,), (2,), (3,)],
                {"fail": 2},
                store=tmp_path,
                progress=False,
                unit="call",
            )
        stored = {p.name: p.stat().st_mtime_ns for p in tmp_path.glob("*.npz")}
        assert sorted(stored) == ["00000.npz", "00002.npz"]
        assert done is None or stored == done
        done = stored


def test_map_calls_on_a_local_pool_run_in_workers():
    with dist.local_pool(2) as pool:
        out = dist.map_calls(tasks.power, [(x,) for x in range(4)], executor=pool, progress=False)
    assert [y for y, _ in out] == [0, 1, 4, 9]
    assert os.getpid() not in {pid for _, pid in out}


def test_sweep_rejects_in_process_options_with_an_executor():
    with dist.local_pool(1) as pool, pytest.raises(ValueError, match="with an executor"):
        sweep_gaits(NEAR, SPEC, executor=pool, chunk=1)


# ---- on a Dask LocalCluster of two worker processes ----


@pytest.fixture(scope="module")
def dask_client():
    import distributed

    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        yield client


@pytest.fixture(scope="module")
def reference(set5_n12):
    """The points solved in this process, one after another, from the default
    guess: `optimize`, the program of ``sweep_gaits(chunk=1)`` (test_sweep.py).
    Cold starts, as in a study; `set5_n12` compiled the program first, so
    that the workers load it from the persistent cache."""
    return [jb.optimize(jb.from_masses(m), SPEC) for m in NEAR]


def _same_results(res, ref):
    assert not res.errors, res.errors
    assert list(res.status) == [s.status for s in ref] == ["converged"] * len(ref), res.status
    np.testing.assert_allclose(res.cot, [s.cot for s in ref], rtol=1e-9)
    np.testing.assert_allclose(res.q, [s.q for s in ref], atol=1e-7)
    assert np.all(res.max_violation < 1e-8)


def test_dask_sweep_equals_in_process_run(dask_client, reference, tmp_path):
    ex = dask_client.get_executor()
    out = tmp_path / "sweep"
    res = sweep_gaits(NEAR, SPEC, executor=ex, out_dir=out, progress=False)
    _same_results(res, reference)
    assert np.all(np.isfinite(res.point_seconds))
    # the files are the in-process sweep's: it loads them all and solves nothing
    again = sweep_gaits(NEAR, SPEC, chunk=1, out_dir=out, progress=False)
    assert again.wall_seconds == 0.0 and again.compile_seconds == 0.0
    assert again.status == res.status and np.array_equal(again.cot, res.cot)


def test_local_pool_sweep_equals_in_process_run(reference):
    with dist.local_pool(2) as pool:
        res = sweep_gaits(NEAR, SPEC, executor=pool, progress=False)
    _same_results(res, reference)


def test_warm_started_tasks_are_small_and_solve_as_optimize(set5_n12):
    """A warm start travels as NumPy values; the tasks, run here on a thread
    pool (this process's compiled programs), give `optimize`'s results."""
    from jaxbiped.gait.optimize import NO_CONTINUATION
    from jaxbiped.studies.sweep import PointTask, _on_host

    task = PointTask(NEAR[0], SPEC, NO_CONTINUATION, _on_host(set5_n12))
    leaves = jax.tree_util.tree_leaves((task.init.params, task.init.result))
    assert not any(isinstance(x, jax.Array) for x in leaves)
    assert len(pickle.dumps(task)) < 100_000
    with cf.ThreadPoolExecutor(1) as ex:
        res = sweep_gaits(NEAR, SPEC, init=set5_n12, executor=ex, progress=False)
    ref = [
        jb.optimize(jb.from_masses(m), SPEC, init=set5_n12, continuation=NO_CONTINUATION)
        for m in NEAR
    ]
    _same_results(res, ref)
    np.testing.assert_array_equal(res.iterations, [s.iterations for s in ref])


def test_dask_task_that_raises_is_reported_and_others_finish(dask_client, tmp_path):
    ts = [{"x": x, "fail": x == 1} for x in range(4)]
    run = dist.run_tasks(
        tasks.square, ts, executor=dask_client.get_executor(), store=tmp_path, progress=False
    )
    assert run.failed == [1] and run.errors[1] == "ValueError: task 1 fails on purpose"
    assert [run.results[i]["y"] for i in (0, 2, 3)] == [0, 4, 9]
    assert sorted(p.name for p in tmp_path.glob("*.npz")) == ["00000.npz", "00002.npz", "00003.npz"]


def test_map_calls_on_dask_run_in_the_workers(dask_client):
    out = dist.map_calls(
        tasks.power, [(x,) for x in range(4)], {"p": 3}, executor=dask_client.get_executor()
    )
    assert [y for y, _ in out] == [0, 1, 8, 27]
    assert os.getpid() not in {pid for _, pid in out}


def test_worker_killed_mid_sweep_loses_no_point(dask_client, tmp_path):
    """SIGKILL of a worker while it solves: Dask starts a new worker and runs
    the lost point again; every point ends solved, its file written once."""
    points = tmp_path / "sweep" / "points"
    watch = Writes(points)
    pids = dask_client.run(os.getpid)
    assert len(pids) == 2
    done = {}

    def sweep():
        done["sweep"] = sweep_gaits(
            SETS, SPEC, executor=dask_client.get_executor(), out_dir=points.parent, progress=False
        )

    th = threading.Thread(target=sweep)
    th.start()
    try:
        _wait_for(lambda: any(points.glob("*.npz")), 600, "a first point")
        busy = [w for w, keys in dask_client.processing().items() if keys]
        assert busy, "no worker is solving: the sweep ended before the kill"
        os.kill(pids[busy[0]], signal.SIGKILL)
        before = {n: set(v) for n, v in watch.versions.items()}
    finally:
        th.join(timeout=900)
    versions = watch.stop()
    assert not th.is_alive(), "the sweep did not finish"
    res = done["sweep"]
    assert not res.errors, res.errors
    assert all(s in jb.nlp.STATUS_NAMES.values() for s in res.status), res.status
    assert sorted(versions) == [f"{i:05d}.npz" for i in range(5)]
    assert all(len(v) == 1 for v in versions.values()), versions  # each written once
    assert all(versions[n] == v for n, v in before.items())
    assert len(before) < 5  # some points were still to solve at the kill
    # the killed worker was replaced
    after = dask_client.run(os.getpid)
    assert len(after) == 2 and pids[busy[0]] not in after.values()


def test_killed_client_restarted_loses_no_point(dask_client, tmp_path):
    """`jaxbiped sweep --scheduler` killed (SIGKILL) after its first point,
    then run again: the points its workers finished are kept, the rerun
    solves only the others, and each file is written once."""
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "jaxbiped.cli", "sweep", "--knots", str(SPEC.knots)]
    cmd += ["--scheduler", dask_client.scheduler.address, "--out", str(out), "--no-progress"]
    watch = Writes(out / "points")
    proc = subprocess.Popen(cmd + ["--json"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        _wait_for(lambda: any((out / "points").glob("*.npz")), 600, "a first point")
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()

    # the workers finish what they were solving for the dead client (and write it)
    def idle():
        running = dask_client.run(lambda dask_worker: len(dask_worker.state.all_running_tasks))
        return not any(running.values())

    _wait_for(idle, 600, "the workers to finish the killed client's points")
    # the watcher polls every 20 ms: look now, so a file renamed into place
    # just before the workers went idle is not missed
    watch.poll()
    before = {n: set(v) for n, v in watch.versions.items()}
    assert 1 <= len(before) < 5, before
    rerun = subprocess.run(cmd + ["--json"], capture_output=True, text=True, timeout=900)
    assert rerun.returncode == 0, rerun.stderr[-3000:]
    summary = json.loads(rerun.stdout.strip().splitlines()[-1])
    versions = watch.stop()
    assert summary["points"] == 5 and summary["errors"] == 0
    assert summary["solved"] == 5 - len(before)  # the rest were loaded, not solved again
    assert sorted(versions) == [f"{i:05d}.npz" for i in range(5)]
    assert all(len(v) == 1 for v in versions.values()), versions
    assert all(versions[n] == v for n, v in before.items())


def test_sweep_command_reads_masses(tmp_path):
    from jaxbiped.cli import build_parser
    from jaxbiped.studies.sweep_cli import _masses

    parse = build_parser().parse_args
    text = tmp_path / "m.txt"
    text.write_text("7, 7, 3, 3, 50\n6 6 4 4 50\n")
    np.save(tmp_path / "m.npy", SETS[:2])
    out = ["--out", str(tmp_path / "o")]
    assert _masses(parse(["sweep", "--masses-file", str(text), *out])).tolist() == [
        [7, 7, 3, 3, 50],
        [6, 6, 4, 4, 50],
    ]
    npy = _masses(parse(["sweep", "--masses-file", str(tmp_path / "m.npy"), *out]))
    np.testing.assert_array_equal(npy, SETS[:2])
    np.testing.assert_array_equal(_masses(parse(["sweep", "--sets", "2", "5", *out])), SETS[[1, 4]])
    with pytest.raises(ValueError, match="--sets"):
        _masses(parse(["sweep", "--sets", "7", *out]))
    with pytest.raises(SystemExit):  # argparse: one engine at a time
        parse(["sweep", "--workers", "2", "--scheduler", "tcp://x:1", *out])


def test_executor_of_the_command_line_options():
    """`dist.executor`: None without options, a local pool for `workers`,
    and a ValueError for both options or workers below 1."""
    with dist.executor() as ex:
        assert ex is None
    with dist.executor(workers=1) as ex:
        assert isinstance(ex, cf.ProcessPoolExecutor)
    with pytest.raises(ValueError, match="not both"):
        with dist.executor(workers=2, scheduler="tcp://127.0.0.1:1"):
            pass
    with pytest.raises(ValueError, match="workers must be an int >= 1"):
        with dist.executor(workers=0):
            pass
