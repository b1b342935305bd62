"""Batched, sharded, resumable sweeps of gait optimizations over mass distributions.

A sweep solves the gait problem for P mass distributions as *one* batched
computation per continuation stage: the stage solve is `vmap`ped over the
parameters, and the batch is laid out over the available devices with a
`jax.sharding.NamedSharding` (one mesh axis, ``"points"``), so the same code
runs on one CPU, several CPU devices
(``XLA_FLAGS=--xla_force_host_platform_device_count=k``), a GPU, or several
hosts after `jax.distributed.initialize`. With one point per device per
chunk, each device runs the unbatched solve instead (`jax.shard_map`), which
on a CPU avoids the batch's lockstep and its per-iteration overhead.

Points are processed in chunks; each finished point is written at once
(atomically) to ``out_dir/points/NNNNN.npz``, so an interrupted sweep, even
one killed with SIGKILL, resumes with the finished points loaded from disk.
Every point keeps its own solver status: a failed point is reported as
failed, never dropped or averaged in.

Given an `executor` (`jaxbiped.distributed`: a local process pool, a Dask
cluster), the points go out instead as independent tasks, one point each
(`PointTask`, solved by `solve_point` with `jaxbiped.gait.optimize`,
unbatched), and the workers write the same point files, so a sweep resumes
from the points of any engine.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec
from tqdm import tqdm

from .. import io, nlp
from ..cache import ProgramCache, join_cache, local_cache_dir
from ..distributed import run_tasks
from ..gait import transcription as tr
from ..gait.continuation import NO_CONTINUATION, Continuation, run_continuation
from ..gait.guess import default_guess
from ..gait.optimize import (
    neutral_multipliers,
    optimize,
    solve_stage,
    solver_options,
    static_key,
)
from ..gait.solution import GaitSolution
from ..gait.spec import GaitSpec
from ..model import from_masses

__all__ = ["GaitSweep", "PointTask", "solve_point", "sweep_gaits"]


@dataclasses.dataclass(frozen=True)
class GaitSweep:
    """Results of `sweep_gaits`, one row per point (P points).

    `masses (P, 5)` kg; `status` (P,) names; `converged (P,)`;
    `iterations (P,)` (all stages, of every attempt the point took);
    `attempts (P,)`: runs of the schedule the point took (1: its first run
    converged; 1 + k: the k-th fallback barrier's run gave its result);
    `cot`, `cot_unregularised`,
    `max_violation (P,)`; trajectories `q, dq (P, N+1, 5)`, `u (P, N, 4)`
    (NaN rows where a point failed before producing a finite iterate).
    `wall_seconds`: in this process, the solves' time (compilation left out);
    with an executor, the elapsed time of the run. `compile_seconds`: the
    compilation time, summed over the worker processes with an executor.
    `errors`: ``{index: message}`` of the points whose task raised (status
    ``"error"``, NaN values), with an executor only. `point_seconds (P,)`:
    with an executor, each point's solve time where this call solved it
    (NaN where it was loaded or raised); None in this process.
    """

    masses: np.ndarray
    status: tuple
    converged: np.ndarray
    iterations: np.ndarray
    attempts: np.ndarray
    cot: np.ndarray
    cot_unregularised: np.ndarray
    max_violation: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    u: np.ndarray
    wall_seconds: float
    compile_seconds: float
    errors: dict = dataclasses.field(default_factory=dict)
    point_seconds: np.ndarray | None = None

    @property
    def failed(self) -> np.ndarray:
        """Indices of the points that did not converge."""
        return np.flatnonzero(~self.converged)

    def rows(self):
        """One dict per point (for tables and JSON)."""
        return [
            dict(
                masses=self.masses[i].tolist(),
                status=self.status[i],
                converged=bool(self.converged[i]),
                iterations=int(self.iterations[i]),
                attempts=int(self.attempts[i]),
                cot=float(self.cot[i]),
                cot_unregularised=float(self.cot_unregularised[i]),
                max_violation=float(self.max_violation[i]),
            )
            for i in range(len(self.status))
        ]


def _check_masses(masses) -> np.ndarray:
    m = np.asarray(masses, dtype=float)
    if m.ndim == 1:
        m = m[None]
    if m.ndim != 2 or m.shape[1] != 5 or m.shape[0] < 1:
        raise ValueError(f"masses must have shape (P, 5), got {np.shape(masses)}")
    if not np.all(np.isfinite(m)) or np.any(m <= 0):
        raise ValueError("masses must be finite and positive")
    return m


def _stack(trees):
    return jax.tree_util.tree_map(lambda *a: jnp.stack(a), *trees)


def _sweep_key(masses_row, spec: GaitSpec, warm: bool) -> str:
    h = hashlib.sha1()
    h.update(np.asarray(masses_row, float).tobytes())
    h.update(
        repr(sorted((f.name, getattr(spec, f.name)) for f in dataclasses.fields(spec))).encode()
    )
    h.update(b"warm" if warm else b"cold")
    return h.hexdigest()[:16]


class _Progress:
    """The sweep's progress bar (tqdm, on stderr): points done, failed, time left.

    Time spent compiling (`compiling`) is shown as such and left out of the
    elapsed solving time, hence out of the rate and the time left."""

    def __init__(self, total, done=0, failed=0, enabled=True):
        self.failed, self.compile_seconds = failed, 0.0
        self.bar = tqdm(
            total=total,
            initial=done,
            unit="point",
            disable=not enabled,
            smoothing=0,
            file=sys.stderr,
            dynamic_ncols=True,
            postfix=self._note(),
            bar_format="{n_fmt}/{total_fmt} points |{bar}| {elapsed} solving, "
            "{remaining} left{postfix}",
        )
        if done >= total:
            self.bar.close()

    def _note(self):
        done = f", compiled in {self.compile_seconds:.0f} s" if self.compile_seconds else ""
        return f"{self.failed} failed{done}"

    def update(self, n_done, n_failed):
        self.failed += n_failed
        self.bar.set_postfix_str(self._note(), refresh=False)
        self.bar.update(n_done)
        if self.bar.n >= self.bar.total:
            self.bar.close()

    @contextlib.contextmanager
    def compiling(self):
        """Shows "compiling" while the block runs; its time is not solving time."""
        self.bar.set_postfix_str("compiling the batched solve (once per process)")
        t0 = time.perf_counter()
        try:
            yield
        finally:
            seconds = time.perf_counter() - t0
            self.compile_seconds += seconds
            if not self.bar.disable:
                # tqdm's own way to leave a pause out of its clock (`tqdm.unpause`)
                self.bar.start_t += seconds
                self.bar.last_print_t += seconds
            self.bar.set_postfix_str(self._note())

    def close(self):
        self.bar.close()


def _batched_solve(spec: GaitSpec, options, mesh=None):
    """The jitted stage solve over a leading points axis: `vmap`ped, or with
    `mesh` (one point per device) the unbatched solve on each device under
    `shard_map`, so that its loops and conditionals stay unbatched."""

    def one(params, z, w, mult, mu, push):
        return solve_stage(params, spec, z, w, options, mult, mu, push)

    # the barrier and bound push are per point: a fallback run parks the
    # points already converged at their own optimum
    if mesh is None:
        return jax.jit(jax.vmap(one, in_axes=(0, 0, None, 0, 0, 0)))
    pts, rep = PartitionSpec("points"), PartitionSpec()

    def per_device(params, z, w, mult, mu, push):
        # this device's block holds one point: drop its axis, and restore it
        params, z, mult, mu, push = jax.tree_util.tree_map(
            lambda a: a[0], (params, z, mult, mu, push)
        )
        return jax.tree_util.tree_map(lambda a: a[None], one(params, z, w, mult, mu, push))

    # check_vma=False: the solver's loops start from unsharded constants
    return jax.jit(
        jax.shard_map(
            per_device,
            mesh=mesh,
            in_specs=(pts, pts, rep, pts, pts, pts),
            out_specs=pts,
            check_vma=False,
        )
    )


_BATCHED: dict = {}
_COMPILED = ProgramCache(maxsize=4)  # compiled batched solves by (problem, options, chunk, devices)


def _chunk_program(fn, ckey, pb, bar):
    """`run_continuation`'s `program` for one chunk with parameters `pb`: the
    compiled batched solve of `ckey`, compiled on first use (timed by `bar`)."""

    def program(z, w, mult, mu, push):
        prog = _COMPILED.get(ckey)
        if prog is None:
            with bar.compiling():  # which also times it, shown or not
                prog = fn.lower(pb, z, w, mult, mu, push).compile()
            _COMPILED.put(ckey, prog)
        return functools.partial(prog, pb)

    return program


def _points_dir(out_dir, m, spec, warm, stages):
    """``out_dir/points`` (made), with the sweep's description in ``out_dir/sweep.json``."""
    if out_dir is None:
        return None
    points = Path(out_dir) / "points"
    points.mkdir(parents=True, exist_ok=True)
    io.atomic_write_json(
        Path(out_dir) / "sweep.json",
        dict(
            masses=m,
            spec={f.name: getattr(spec, f.name) for f in dataclasses.fields(spec)},
            warm_start=warm,
            stages=stages,
            versions=io.package_versions(),
        ),
    )
    return points


def _sweep_tasks(m, spec, init, continuation, options, out_dir, executor, progress):
    """`sweep_gaits` with one task per point on `executor` (`run_tasks`)."""
    changes = _option_changes(options, spec)
    if continuation is None:
        continuation = NO_CONTINUATION if init is not None else Continuation()
    warm = init is not None
    points = _points_dir(out_dir, m, spec, warm, continuation.stages(spec))
    cache = local_cache_dir()
    start = _on_host(init)
    tasks = [PointTask(m[i], spec, continuation, start, changes, cache) for i in range(len(m))]
    run = run_tasks(
        solve_point,
        tasks,
        executor=executor,
        store=points,
        keys=[_sweep_key(row, spec, warm) for row in m],
        progress=progress,
        unit="point",
        is_failure=lambda r: not r["converged"],
    )
    P, n1, ni = len(m), spec.knots + 1, spec.n_inputs
    out = dict(
        status=["error"] * P,
        converged=np.zeros(P, bool),
        iterations=np.zeros(P, int),
        attempts=np.zeros(P, int),
        cot=np.full(P, np.nan),
        cot_unregularised=np.full(P, np.nan),
        max_violation=np.full(P, np.nan),
        q=np.full((P, n1, 5), np.nan),
        dq=np.full((P, n1, 5), np.nan),
        u=np.full((P, ni, 4), np.nan),
    )
    seconds, compile_s = np.full(P, np.nan), 0.0
    for i, r in enumerate(run.results):
        if r is None:
            continue
        for k in out:
            if k in r:  # a point file of an older version may lack some
                out[k][i] = r[k]
        if not run.loaded[i]:
            seconds[i] = r.get("solve_seconds", np.nan)
            compile_s += r.get("compile_seconds", 0.0)
    return GaitSweep(
        masses=m,
        status=tuple(str(s) for s in out.pop("status")),
        **out,
        wall_seconds=run.wall_seconds,
        compile_seconds=compile_s,
        errors=dict(run.errors),
        point_seconds=seconds,
    )


def _point_summary(spec, params, x):
    traj = tr.unflatten(x, spec)
    data = tr.GaitData.make(params, spec)
    return traj, tr.cot(traj, data, spec), tr.cot_unregularised(traj, data, spec)


@dataclasses.dataclass(frozen=True)
class PointTask:
    """One point of a sweep as a worker receives it: small and picklable.

    `masses (5,)` kg; `spec`; `continuation`; `init`: the warm start (a
    `GaitSolution` with NumPy leaves) or None; `option_changes`: ``(name,
    value)`` of the `SolverOptions` fields that differ from
    ``solver_options(spec)`` (the worker builds the rest, so the knot
    structure is not shipped with every task); `cache_dir`: the client's
    persistent compilation cache folder, used by a worker that has none
    where the folder exists (a shared filesystem).
    """

    masses: np.ndarray
    spec: GaitSpec
    continuation: Continuation
    init: GaitSolution | None = None
    option_changes: tuple = ()
    cache_dir: str | None = None


_WORKER_OPTIONS: dict = {}  # a worker's options by (spec, changes): one compile per pair


def _worker_options(spec: GaitSpec, changes: tuple):
    if not changes:
        return None  # optimize's own default, built once per process
    key = (static_key(spec), hashlib.sha1(repr(changes).encode()).hexdigest())
    if key not in _WORKER_OPTIONS:
        _WORKER_OPTIONS[key] = dataclasses.replace(solver_options(spec), **dict(changes))
    return _WORKER_OPTIONS[key]


def _same(a, b) -> bool:
    try:
        return a is b or bool(a == b)
    except Exception:  # arrays, or values that do not compare: treat as changed
        return False


def _option_changes(options, spec: GaitSpec) -> tuple:
    if options is None:
        return ()
    if not isinstance(options, nlp.SolverOptions):
        raise ValueError(f"options must be a SolverOptions or None, got {type(options).__name__}")
    default = solver_options(spec)
    return tuple(
        (f.name, getattr(options, f.name))
        for f in dataclasses.fields(options)
        if not _same(getattr(options, f.name), getattr(default, f.name))
    )


def _on_host(sol: GaitSolution | None):
    """`sol` with NumPy leaves: what a task carries is values, not device arrays."""
    return None if sol is None else sol.on_host()


def solve_point(task: PointTask) -> dict:
    """Solve one sweep point in this process (`jaxbiped.gait.optimize`,
    unbatched), for `jaxbiped.distributed.run_tasks`: the point file's
    entries, plus `solve_seconds` and `compile_seconds` (s)."""
    spec = task.spec
    join_cache(task.cache_dir)
    sol = optimize(
        from_masses(task.masses),
        spec,
        init=task.init,
        continuation=task.continuation,
        options=_worker_options(spec, task.option_changes),
    )
    # each run of the schedule solves all its stages (one problem: no parking)
    attempts = len(sol.stages) // len(task.continuation.stages(spec))
    return dict(
        masses=np.asarray(task.masses, float),
        status=sol.status,
        converged=sol.converged,
        iterations=sol.iterations,
        attempts=attempts,
        cot=sol.cot,
        cot_unregularised=sol.cot_unregularised,
        max_violation=float(sol.result.max_violation),
        q=sol.q,
        dq=sol.dq,
        u=sol.u,
        solve_seconds=sol.solve_seconds,
        compile_seconds=sol.compile_seconds if np.isfinite(sol.compile_seconds) else 0.0,
    )


def sweep_gaits(
    masses,
    spec: GaitSpec = GaitSpec(),
    *,
    init: GaitSolution | None = None,
    continuation: Continuation | None = None,
    options: nlp.SolverOptions | None = None,
    chunk: int | None = None,
    out_dir=None,
    devices=None,
    vectorize: bool | None = None,
    executor=None,
    progress: bool = True,
) -> GaitSweep:
    """Optimize the gait for each mass distribution, batched under `vmap`.

    Args:
        masses: `(P, 5)` link masses in kg (paper order: stance tibia, stance
            femur, swing femur, swing tibia, torso); lengths are the paper's.
        spec: the gait problem, shared by all points.
        init: a `GaitSolution` to warm-start every point from (one stage at
            the spec's cost, its primal and dual values); default: the default
            guess of each point and the full `continuation`.
        chunk: points per batched solve, rounded up to a multiple of the
            device count. Default: one point per device on CPU devices, all
            points elsewhere (or with `vectorize=True`). A batch runs in
            lockstep until its slowest point is done, so on a CPU host, where a
            batch adds no parallel width, one point per device is much faster
            (`benchmarks/sweep_throughput.py`: 32 warm points in 16 s against
            240 s as one batch); one large batch is the form for accelerators.
            Smaller chunks also save finished points sooner.
        out_dir: directory for point-by-point results; a rerun with the
            same arguments loads the finished points and solves only the rest.
        devices: devices to shard each chunk over (default `jax.devices()`).
        vectorize: solve a device's points as one `vmap`ped batch (True),
            or, with one point per device, run the unbatched solve on each
            device (False: under `vmap` every iteration of the batch pays for its
            slowest point's loops, about twice the unbatched cost even for a
            batch of one). Default: False when the chunk holds one point per
            device, else True.
        executor: a `concurrent.futures.Executor` (`jaxbiped.distributed.local_pool`,
            a Dask client's ``get_executor()``) to solve the points on, one
            task per point (`solve_point`), instead of in this process;
            `chunk`, `devices` and `vectorize` do not apply. The point files
            are the same, so either form resumes the other's sweep; give
            `out_dir` so that a killed worker or client loses no finished point.
        progress: show a progress bar on stderr.

    Returns:
        a `GaitSweep`.
    """
    m = _check_masses(masses)
    if not isinstance(spec, GaitSpec):
        raise ValueError(f"spec must be a GaitSpec, got {type(spec).__name__}")
    if init is not None and not isinstance(init, GaitSolution):
        raise ValueError("init must be a GaitSolution or None")
    P = m.shape[0]
    if executor is not None:
        if chunk is not None or devices is not None or vectorize is not None:
            raise ValueError(
                "chunk, devices and vectorize are for the sweep in this process; "
                "with an executor each task is one point"
            )
        return _sweep_tasks(m, spec, init, continuation, options, out_dir, executor, progress)
    devices = list(jax.devices() if devices is None else devices)
    nd = len(devices)
    if chunk is None:
        on_cpu = all(d.platform == "cpu" for d in devices)
        chunk = nd if on_cpu and vectorize is not True else P
    chunk = int(chunk)
    if chunk < 1:
        raise ValueError(f"chunk must be >= 1, got {chunk}")
    chunk = -(-chunk // nd) * nd  # a multiple of the device count
    if vectorize is None:
        vectorize = chunk > nd
    if not isinstance(vectorize, (bool, np.bool_)):
        raise ValueError(f"vectorize must be True, False or None, got {vectorize!r}")
    if not vectorize and chunk != nd:
        raise ValueError(
            f"vectorize=False needs one point per device: chunk = {nd} "
            f"(the device count), got chunk = {chunk}"
        )
    options = solver_options(spec) if options is None else options
    if continuation is None:
        continuation = NO_CONTINUATION if init is not None else Continuation()
    stages = continuation.stages(spec)
    warm = init is not None

    points = _points_dir(out_dir, m, spec, warm, stages)

    n1, ni = spec.knots + 1, spec.n_inputs
    out = dict(
        status=[None] * P,
        converged=np.zeros(P, bool),
        iterations=np.zeros(P, int),
        attempts=np.zeros(P, int),
        cot=np.full(P, np.nan),
        cot_unregularised=np.full(P, np.nan),
        max_violation=np.full(P, np.nan),
        q=np.full((P, n1, 5), np.nan),
        dq=np.full((P, n1, 5), np.nan),
        u=np.full((P, ni, 4), np.nan),
    )

    def path(i):
        return points / f"{i:05d}.npz"

    todo = []
    for i in range(P):
        if points is not None and path(i).exists():
            with np.load(path(i)) as f:
                if str(f["key"]) == _sweep_key(m[i], spec, warm):
                    for k in out:
                        if k not in f:  # a point file of an older version
                            continue
                        out[k][i] = f[k].item() if f[k].ndim == 0 and k != "status" else f[k]
                    out["status"][i] = str(f["status"])
                    continue
        todo.append(i)

    bar = _Progress(
        P,
        P - len(todo),
        enabled=progress,
        failed=int(
            sum(1 for i in range(P) if out["status"][i] is not None and not out["converged"][i])
        ),
    )
    mesh = Mesh(np.array(devices), ("points",))
    shard = NamedSharding(mesh, PartitionSpec("points"))
    rep = NamedSharding(mesh, PartitionSpec())
    key = (static_key(spec), options, None if vectorize else tuple(devices))
    fn = _BATCHED.get(key)
    if fn is None:
        fn = _BATCHED[key] = _batched_solve(spec, options, None if vectorize else mesh)
    wall = 0.0
    ckey = (key, chunk, tuple(devices), warm)

    def place(tree, per_point):
        return jax.device_put(tree, shard if per_point else rep)

    for c0 in range(0, len(todo), chunk):
        idx = todo[c0 : c0 + chunk]
        padded = idx + [idx[-1]] * (chunk - len(idx))  # pad with copies, dropped below
        params = [from_masses(m[i]) for i in padded]
        if warm:
            z = [tr.flatten(init.trajectory)] * chunk
            mult = [init.result.multipliers] * chunk
        else:
            z = [tr.flatten(default_guess(p, spec)) for p in params]
            mult = [neutral_multipliers(p, spec) for p in params]
        pb = jax.device_put(_stack(params), shard)
        z0 = jax.device_put(jnp.stack(z), shard)
        mult0 = jax.device_put(_stack(mult), shard)
        run = run_continuation(
            _chunk_program(fn, ckey, pb, bar),
            z0,
            mult0,
            stages,
            continuation.attempts(options),
            cold=not warm,
            cold_start=(options.mu_init, options.bound_push),
            points=(chunk,),
            place=place,
        )
        wall += run.wall_seconds
        res, iters, tries = run.result, run.iterations, run.attempts
        status = nlp.status_name(res.status)
        conv = np.asarray(res.converged)
        viol = np.asarray(res.max_violation)
        xs = np.asarray(res.x)
        n_fail = 0
        for j, i in enumerate(idx):
            p = params[j]
            traj, c, cu = _point_summary(spec, p, jnp.asarray(xs[j]))
            row = dict(
                status=status[j],
                converged=bool(conv[j]),
                iterations=int(iters[j]),
                attempts=int(tries[j]),
                cot=float(c),
                cot_unregularised=float(cu),
                max_violation=float(viol[j]),
                q=np.asarray(traj.q),
                dq=np.asarray(traj.dq),
                u=np.asarray(traj.u),
            )
            for k, v in row.items():
                out[k][i] = v
            n_fail += not row["converged"]
            if points is not None:
                io.atomic_savez(
                    path(i),
                    key=np.array(_sweep_key(m[i], spec, warm)),
                    masses=m[i],
                    **{k: np.asarray(v) for k, v in row.items()},
                )
        bar.update(len(idx), n_fail)
    bar.close()

    return GaitSweep(
        masses=m,
        status=tuple(out["status"]),
        converged=out["converged"],
        iterations=out["iterations"],
        attempts=out["attempts"],
        cot=out["cot"],
        cot_unregularised=out["cot_unregularised"],
        max_violation=out["max_violation"],
        q=out["q"],
        dq=out["dq"],
        u=out["u"],
        wall_seconds=wall,
        compile_seconds=bar.compile_seconds,
    )
