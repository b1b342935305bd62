"""Independent tasks on any `concurrent.futures.Executor`, with results kept on disk.

A study made of independent solves (a sweep over mass distributions, the
starts of a multi-start search) is run by `run_tasks`: each task is a small,
picklable description (numbers, a `GaitSpec`, options), and a module-level
function turns one task into a dict of arrays. The work can go to any
executor:

- none (default): in this process, one task after another;
- `local_pool(workers)`: a pool of local processes (``spawn``ed: JAX is not
  fork-safe), one task per process at a time;
- Dask: ``dask.distributed.Client(...).get_executor()``, from a
  ``LocalCluster`` on a laptop to a scheduler address on a cluster
  (`dask_executor`; Dask is the optional extra
  ``pip install 'jaxbiped[distributed]'``).

No compiled program or device array crosses a process boundary: each worker
process compiles what its tasks need once and keeps it (in memory, and in
JAX's persistent compilation cache where one is on; see `jaxbiped.cache`).

With a `store` folder, each finished result is written at once, atomically,
to ``store/NNNNN.npz`` (the task's index) with the task's key, by the worker
that computed it, and again by the client if it cannot see the worker's file
(a cluster without a shared filesystem). A killed worker or client, or a
restarted cluster, loses only the tasks in flight, and a rerun with the same
store loads the finished ones instead of running them; a task run twice (a
worker lost after finishing) finds its result on disk and returns it. Two
writers of one file each replace it whole, never halfway.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import hashlib
import multiprocessing
import os
import pickle
import sys
import time
import zipfile
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from .atomic import atomic_savez
from .cache import join_cache, local_cache_dir

__all__ = [
    "TaskRun",
    "add_executor_options",
    "check_executor_options",
    "dask_executor",
    "executor",
    "local_pool",
    "map_calls",
    "on_host",
    "run_tasks",
    "task_key",
]

# the XLA:CPU settings of one intra-op thread (a worker per core, not two
# thread pools fighting over the same cores)
_ONE_THREAD_FLAGS = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"


@dataclasses.dataclass(frozen=True)
class TaskRun:
    """Outcome of `run_tasks`, one entry per task (T tasks).

    Attributes:
        results: the task's result dict (numpy arrays; 0-d values as Python
            scalars), or None where it raised.
        errors: ``{index: "ExceptionType: message"}`` of the tasks that raised
            (a worker lost for good included); never written to the store, so
            a rerun tries them again.
        loaded: (T,) bool, True where the result came from the store (this
            call did not run the task).
        wall_seconds: the call's elapsed time, s.
    """

    results: list
    errors: dict
    loaded: np.ndarray
    wall_seconds: float

    @property
    def failed(self) -> list:
        """Indices of the tasks that raised."""
        return sorted(self.errors)


def task_key(task) -> str:
    """The default key of a task: a digest of its pickle (16 hex digits)."""
    return hashlib.sha1(pickle.dumps(task, protocol=4)).hexdigest()[:16]


def _plain(value):
    a = np.asarray(value)
    if a.dtype == object:
        raise ValueError(f"a result value must be numeric, boolean or text, got {type(value)}")
    return a.item() if a.ndim == 0 else a


def _check_result(result) -> dict:
    if not isinstance(result, dict) or not all(isinstance(k, str) for k in result):
        raise ValueError(f"a task's result must be a dict with str keys, got {type(result)}")
    if "key" in result:
        raise ValueError("a task's result must not use the name 'key' (the store's own)")
    return {k: _plain(v) for k, v in result.items()}


def _load(path: Path, key: str) -> dict | None:
    """The result stored at `path` under `key`, or None (absent, another key, unreadable)."""
    try:
        with open(path, "rb") as fh, np.load(fh) as f:
            if "key" not in f or str(f["key"]) != key:
                return None
            return {k: _plain(f[k]) for k in f.files if k != "key"}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None


def _save(path: Path, key: str, result: dict) -> None:
    atomic_savez(path, key=np.array(key), **{k: np.asarray(v) for k, v in result.items()})


def _run_one(fn, task, key: str, path: str | None):
    """One task, in whichever process runs it: its stored result if there is
    one, else ``fn(task)``, written to `path` before it is returned."""
    if path is not None:
        done = _load(Path(path), key)
        if done is not None:
            return done
    result = _check_result(fn(task))
    if path is not None:
        _save(Path(path), key, result)
    return result


def _error(exc: BaseException) -> str:
    text = str(exc)
    return type(exc).__name__ + (f": {text}" if text else "")


def run_tasks(
    fn: Callable,
    tasks: Sequence,
    *,
    executor: cf.Executor | None = None,
    store=None,
    keys: Sequence[str] | None = None,
    progress: bool = True,
    unit: str = "task",
    is_failure: Callable[[dict], bool] | None = None,
) -> TaskRun:
    """Run ``fn(task)`` for every task, on `executor`, keeping the results in `store`.

    Args:
        fn: a module-level function (pickled by reference) of one task,
            returning a dict of numbers, booleans, text or numeric arrays.
            It runs in the worker processes, each of which keeps what it
            compiles for the next task.
        tasks: picklable task descriptions; keep them small (values, specs,
            options: never compiled programs or device arrays).
        executor: any `concurrent.futures.Executor` (`local_pool`, a Dask
            client's ``get_executor()``); None runs the tasks here, in order.
        store: a folder for the results, ``store/NNNNN.npz`` by task index,
            each with its task's key. A result already stored under the same
            key is loaded instead of run. On a cluster the folder must be on
            a filesystem the workers share for a killed client to keep the
            results finished after it died.
        keys: one string per task that identifies it in the store (default:
            `task_key`, a digest of the pickled task).
        progress: show a progress bar on stderr (done, failed, rate, time left).
        unit: what the bar counts ("task", "point").
        is_failure: ``is_failure(result)`` marks a finished result as failed
            on the bar (e.g. a solve that did not converge); raised tasks always are.

    Returns:
        a `TaskRun`. A task that raises is reported in `TaskRun.errors` and
        does not stop the others.

    Raises:
        ValueError: for a non-callable `fn` or keys that do not match the tasks.
    """
    from tqdm import tqdm

    if not callable(fn):
        raise ValueError(f"fn must be callable, got {type(fn).__name__}")
    if executor is not None and not isinstance(executor, cf.Executor):
        raise ValueError(
            f"executor must be a concurrent.futures.Executor or None, got {type(executor).__name__}"
        )
    tasks = list(tasks)
    n = len(tasks)
    keys = [task_key(t) for t in tasks] if keys is None else [str(k) for k in keys]
    if len(keys) != n:
        raise ValueError(f"keys must have one entry per task ({n}), got {len(keys)}")
    t0 = time.perf_counter()
    paths = [None] * n
    if store is not None:
        store = Path(store).resolve()
        store.mkdir(parents=True, exist_ok=True)
        paths = [store / f"{i:05d}.npz" for i in range(n)]
    results: list = [None] * n
    loaded = np.zeros(n, bool)
    for i, p in enumerate(paths):
        if p is not None:
            results[i] = _load(p, keys[i])
            loaded[i] = results[i] is not None
    errors: dict = {}

    def bad(r):
        return is_failure is not None and bool(is_failure(r))

    todo = [i for i in range(n) if not loaded[i]]
    bar = tqdm(
        total=n,
        initial=n - len(todo),
        unit=unit,
        disable=not progress,
        smoothing=0,
        file=sys.stderr,
        dynamic_ncols=True,
        bar_format="{n_fmt}/{total_fmt} " + unit + "s |{bar}| {elapsed}, {rate_fmt}, "
        "{remaining} left{postfix}",
    )
    n_failed = sum(bad(results[i]) for i in range(n) if loaded[i])
    bar.set_postfix_str(f"{n_failed} failed")

    def finish(i, result=None, exc=None):
        nonlocal n_failed
        if exc is not None:
            errors[i] = _error(exc)
        else:
            results[i] = result
            # the worker wrote it; on a cluster without a shared folder, the client does
            if paths[i] is not None and _load(paths[i], keys[i]) is None:
                _save(paths[i], keys[i], result)
        n_failed += exc is not None or bad(result)
        bar.set_postfix_str(f"{n_failed} failed", refresh=False)
        bar.update(1)

    try:
        if executor is None:
            for i in todo:
                try:
                    finish(i, _run_one(fn, tasks[i], keys[i], None))
                except Exception as exc:
                    finish(i, exc=exc)
        else:
            futures = {}
            try:
                for i in todo:
                    path = None if paths[i] is None else str(paths[i])
                    futures[executor.submit(_run_one, fn, tasks[i], keys[i], path)] = i
                for f in cf.as_completed(futures):
                    try:
                        r = f.result()
                    except Exception as exc:  # the task raised, or its worker was lost
                        finish(futures[f], exc=exc)
                    else:
                        finish(futures[f], r)
            finally:
                for f in futures:  # after an interrupt: the tasks not yet started
                    f.cancel()
    finally:
        bar.close()
    return TaskRun(
        results=results, errors=errors, loaded=loaded, wall_seconds=time.perf_counter() - t0
    )


def on_host(tree):
    """`tree` with its device arrays as NumPy arrays, every other leaf as it is:
    what a task or a result sent to another process should carry."""
    import jax

    return jax.tree_util.tree_map(lambda x: np.asarray(x) if isinstance(x, jax.Array) else x, tree)


@dataclasses.dataclass(frozen=True)
class _Call:
    """``fn(*args, **kwargs)`` as a worker receives it; `cache_dir`: the
    client's persistent compilation cache folder, for a worker with none."""

    fn: Callable
    args: tuple
    kwargs: dict
    cache_dir: str | None


def _run_call(call: _Call) -> dict:
    join_cache(call.cache_dir)
    blob = pickle.dumps(call.fn(*call.args, **call.kwargs), protocol=pickle.HIGHEST_PROTOCOL)
    return {"result": np.frombuffer(blob, np.uint8)}


def map_calls(
    fn: Callable,
    args: Sequence[tuple],
    kwargs: dict | None = None,
    *,
    executor: cf.Executor | None = None,
    store=None,
    progress: bool = True,
    unit: str = "task",
) -> list:
    """``[fn(*a, **kwargs) for a in args]``, each call a task of `run_tasks` on `executor`.

    For the studies whose parts are independent calls of one public function
    (a gain study per gait, push margins per gain, a co-design chain per block
    of weights). `fn` must be module-level (pickled by reference) and its
    arguments and result picklable; pass NumPy arrays, not device arrays.
    Each result crosses back pickled (in `store`, if given, one file per call).

    Raises:
        RuntimeError: naming every call that raised, after the others finished
            (their results are in `store`, so a rerun runs only the failed ones).
    """
    kwargs = {} if kwargs is None else dict(kwargs)
    cache = local_cache_dir()
    calls = [_Call(fn, tuple(a), kwargs, cache) for a in args]
    run = run_tasks(_run_call, calls, executor=executor, store=store, progress=progress, unit=unit)
    if run.errors:
        failed = "; ".join(f"{unit} {i}: {e}" for i, e in sorted(run.errors.items()))
        raise RuntimeError(f"{getattr(fn, '__name__', fn)} failed on the executor: {failed}")
    return [pickle.loads(np.asarray(r["result"], np.uint8).tobytes()) for r in run.results]


def _init_worker(flags: str | None, cache_dir: str | None) -> None:
    if flags:
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + flags).strip()
    if cache_dir:
        from .cache import enable_compilation_cache

        with contextlib.suppress(OSError):
            enable_compilation_cache(cache_dir)


def _check_workers(workers) -> int:
    if workers is None:
        return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else 1)
    if not (isinstance(workers, (int, np.integer)) and not isinstance(workers, bool)) or (
        workers < 1
    ):
        raise ValueError(f"workers must be an int >= 1 or None, got {workers!r}")
    return int(workers)


def local_pool(workers: int | None = None, *, one_thread: bool = False) -> cf.ProcessPoolExecutor:
    """A pool of `workers` local processes (default: one per core available), ``spawn``ed.

    Each worker uses this process's persistent compilation cache folder, if
    one is on (`jaxbiped.enable_compilation_cache`), so that all but the
    first load the programs the first compiled. `one_thread`: each worker's
    XLA runs its operations on one thread (``XLA_FLAGS``). Off by default:
    the flags change the compiled programs, so the workers would neither
    share this process's cached programs nor round exactly as it does.

    A worker process that dies (killed, out of memory) breaks a Python
    process pool: its tasks in flight and those not yet started are reported
    failed by `run_tasks`, the finished ones are kept, and a rerun resumes.
    Dask (`dask_executor`) replaces a lost worker and reruns its tasks.
    """
    n = _check_workers(workers)
    return cf.ProcessPoolExecutor(
        max_workers=n,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_init_worker,
        initargs=(_ONE_THREAD_FLAGS if one_thread else None, local_cache_dir()),
    )


def _dask():
    try:
        import distributed
    except ImportError as exc:
        raise ImportError(
            "Dask is not installed: pip install 'jaxbiped[distributed]' "
            "(or pip install 'dask[distributed]')"
        ) from exc
    return distributed


def _worker_env(one_thread: bool) -> dict:
    """Environment of a local Dask worker: this process's compilation cache,
    and optionally one intra-op thread in XLA."""
    env = {}
    cache = local_cache_dir()
    if cache:
        env["JAX_COMPILATION_CACHE_DIR"] = cache
    if one_thread:
        env["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + _ONE_THREAD_FLAGS).strip()
    return env


@contextlib.contextmanager
def dask_executor(
    scheduler: str | None = None, *, workers: int | None = None, one_thread: bool = False
):
    """A Dask client's executor (``Client.get_executor()``), closed on exit.

    `scheduler`: the address of a running Dask scheduler (``tcp://host:8786``),
    whose workers run the tasks; None starts a ``LocalCluster`` of `workers`
    processes (default: one per core), one task at a time each, for as long
    as the block runs (`one_thread`: as for `local_pool`). Dask replaces a
    worker that dies and runs its unfinished tasks elsewhere.

    Raises:
        ImportError: Dask is not installed (``pip install 'jaxbiped[distributed]'``).
        ValueError: `scheduler` given together with `workers`.
    """
    distributed = _dask()
    if scheduler is not None and workers is not None:
        raise ValueError("workers is for a local cluster: give scheduler or workers, not both")
    with contextlib.ExitStack() as stack:
        if scheduler is None:
            cluster = stack.enter_context(
                distributed.LocalCluster(
                    n_workers=_check_workers(workers),
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                    env=_worker_env(one_thread),
                )
            )
            client = stack.enter_context(distributed.Client(cluster))
        else:
            client = stack.enter_context(distributed.Client(scheduler))
        yield client.get_executor()


@contextlib.contextmanager
def executor(workers: int | None = None, scheduler: str | None = None):
    """The executor a command line's ``--workers N`` / ``--scheduler ADDRESS``
    ask for, closed on exit: `local_pool(workers)`, `dask_executor(scheduler)`,
    or None (in this process) when both are None.

    Raises:
        ValueError: both given, or `workers` below 1.
    """
    if workers is not None and scheduler is not None:
        raise ValueError("give workers or scheduler, not both")
    if workers is not None:
        with local_pool(_check_workers(workers)) as pool:
            yield pool
    elif scheduler is not None:
        with dask_executor(scheduler) as ex:
            yield ex
    else:
        yield None


def add_executor_options(parser, runs: str) -> None:
    """Add a command's ``--workers N`` and ``--scheduler ADDRESS`` (one or the
    other) to an argparse parser; `runs`: what they run, for the help text."""
    e = parser.add_mutually_exclusive_group()
    e.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help=f"run {runs} on N local worker processes",
    )
    e.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help=f"run {runs} on the workers of a running Dask scheduler (e.g. tcp://host:8786; "
        "needs pip install 'jaxbiped[distributed]')",
    )


def check_executor_options(args) -> None:
    """ValueError naming ``--workers`` when it is below 1: for a command to
    call before its expensive work (`executor` would say it only later)."""
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
