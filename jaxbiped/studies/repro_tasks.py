"""The independent stages of `reproduce` as picklable tasks, for an executor.

The gait stages of the five sets are independent of each other, and the
closed-loop and multi-start stages of the sets depend only on the gaits: each
batch runs on any `concurrent.futures.Executor` (`jaxbiped.distributed`'s
`local_pool`, a Dask client's ``get_executor()``). A task names a function of
`repro_stages` and carries its arguments (the grid and plain records), never
a compiled program. Each finished stage's result is kept in a task store
under ``stages/tasks/`` by the worker that ran it, so a killed client loses
no finished stage; the client then saves it as the stage's own file.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time

import numpy as np

from ..atomic import json_text
from ..cache import join_cache, local_cache_dir
from . import repro_stages

__all__ = ["StageTask", "run_stage", "run_stages"]


@dataclasses.dataclass(frozen=True)
class StageTask:
    """One stage as a worker receives it.

    Attributes:
        function: the name of a `repro_stages` function.
        args: its positional arguments (a `ReproConfig`, set numbers, records).
        cache_dir: the client's persistent compilation cache folder, used by
            a worker that has none.
    """

    function: str
    args: tuple
    cache_dir: str | None = None


def run_stage(task: StageTask) -> dict:
    """Run one stage here, for `jaxbiped.distributed.run_tasks`: its result
    as JSON text (bytes) under ``"result"``, and the seconds it took."""
    join_cache(task.cache_dir)
    t0 = time.perf_counter()
    out = getattr(repro_stages, task.function)(*task.args)
    if task.function == "solve_set":
        out = out[0]  # the record; the solution object stays in the worker
    # the stage file's own encoding (numpy scalars and arrays as numbers and lists)
    text = json_text(out, indent=None)
    return dict(result=np.frombuffer(text.encode(), np.uint8), seconds=time.perf_counter() - t0)


def run_stages(store, batch: str, items, executor, progress: bool = True) -> dict:
    """``{name: result}`` of the stages ``items = [(name, key, function, args)]``:
    those saved in `store` (a `StageStore`) under their key are loaded, the
    others run on `executor`, each saved as its stage file once it is back.
    The workers keep the results in ``stages/tasks/<batch>/`` until then (the
    folder is removed once every stage of the batch is saved).

    Raises:
        RuntimeError: naming each stage that raised, after the others are saved.
    """
    from ..distributed import run_tasks

    out, todo = {}, []
    for name, key, function, args in items:
        saved = store.saved(name, key)
        if saved is None:
            todo.append((name, key, StageTask(function, args, local_cache_dir())))
        else:
            out[name] = saved
    if not todo:
        return out
    for name, _, _ in todo:
        store.log(f"{name}: sent to the executor")
    tasks = store.dir / "tasks" / batch
    run = run_tasks(
        run_stage,
        [t for _, _, t in todo],
        executor=executor,
        store=tasks,
        keys=[f"{name}-{key}" for name, key, _ in todo],
        progress=progress,
        unit="stage",
    )
    for (name, key, _), res in zip(todo, run.results, strict=True):
        if res is not None:
            result = json.loads(bytes(np.asarray(res["result"], np.uint8)).decode())
            out[name] = store.put(name, key, result, float(res["seconds"]))
    if run.errors:
        failed = "; ".join(f"{todo[i][0]}: {e}" for i, e in sorted(run.errors.items()))
        raise RuntimeError(f"stages failed on the executor (the others are saved): {failed}")
    shutil.rmtree(tasks, ignore_errors=True)
    return out
