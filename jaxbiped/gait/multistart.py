"""Multi-start search: solve the gait NLP from a family of starts, keep the distinct optima.

The gait problem has many local optima (`docs/formulation.md`), and which one
a solve reaches decides whether the robot walks. `multistart` solves it from
the K starts of `start_family` (start 0 the default guess, so `starts=1` is
`optimize`), each through the full continuation with its fallbacks, and
groups the converged solves into distinct optima ranked by COT. Every start
keeps its own status; failures are reported, never dropped.

Three ways to run the K solves:

- ``"loop"``: one solve after the other, all through one compiled program;
- ``"batch"``: one `vmap`ped batch per continuation stage. A batch runs in
  lockstep until its slowest start is done, and on a CPU a batch adds no
  parallel width, so there the loop is faster (`benchmarks/multistart.py`
  measures both); on an accelerator the batch is the form;
- ``executor=``: each start a task of `jaxbiped.distributed.run_tasks` on
  any `concurrent.futures.Executor` (`jaxbiped.distributed.local_pool`, a
  Dask client's executor), so the starts run side by side in other
  processes, one per core or across a cluster.

``"auto"`` (the default) picks the loop on a CPU backend and the batch
elsewhere.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import functools
import pickle
import time
from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from .. import nlp
from ..cache import join_cache, local_cache_dir
from ..model import BipedParams
from . import transcription as tr
from .continuation import Continuation, run_continuation
from .optimize import (
    _COMPILED,
    _reporter,
    build_solution,
    neutral_multipliers,
    optimize,
    solve_stage,
    solver_options,
    static_key,
)
from .solution import GaitSolution
from .spec import GaitSpec
from .starts import StartRanges, start_family

#: Largest constraint violation (scaled units) of a start counted as an optimum.
VIOLATION_TOL = 1e-8


@dataclasses.dataclass(frozen=True)
class GaitTraits:
    """What a user should see about an optimum before trusting it.

    Attributes:
        knee_max: largest knee angle over the step, either leg (rad); > 0 is a
            knee bent backwards (hyperextended). The knee limit is off by
            default (`GaitSpec.knee_limit`).
        hyperextended: `knee_max > 1e-3` rad.
        torso_turns: the torso's mean angle in whole turns (0 upright; an NLP
            without angle wrapping also has copies of a gait 2 pi away).
        peak_torque: largest |u| over joints and intervals (N m).
        swing_rotation: the swing tibia's net rotation over the step (rad;
            2 asin(d / 2 leg) for a straight-leg step of stride d).
        direction: "forward" when that rotation is within half a turn of the
            straight-leg step's, "full turn" when the leg swings over the top
            instead.
    """

    knee_max: float
    hyperextended: bool
    torso_turns: int
    peak_torque: float
    swing_rotation: float
    direction: str


def gait_traits(sol: GaitSolution) -> GaitTraits:
    """The `GaitTraits` of one solved gait."""
    q, u = np.asarray(sol.q), np.asarray(sol.u)
    knee = float(np.max(q[:, 2:4]))
    # absolute swing-tibia angle th4 = q5 + q2 + q4, unwrapped along the knots
    th4 = np.unwrap(q[:, 4] + q[:, 1] + q[:, 3])
    rot = float(th4[-1] - th4[0])
    ref = default_rotation(sol)
    return GaitTraits(
        knee_max=knee,
        hyperextended=knee > 1e-3,
        torso_turns=int(np.round(np.mean(q[:, 4]) / (2 * np.pi))),
        peak_torque=float(np.max(np.abs(u))) if u.size else 0.0,
        swing_rotation=rot,
        direction="forward" if abs(rot - ref) < np.pi else "full turn",
    )


def default_rotation(sol: GaitSolution) -> float:
    """Net swing-tibia rotation of a straight-leg step of the same stride (rad)."""
    lengths = np.asarray(sol.params.lengths)
    leg = float(min(lengths[0] + lengths[2], lengths[1] + lengths[3]))
    a = np.arcsin(min(float(sol.spec.stride) / (2 * leg), 0.999))
    # from pi - a (foot behind) to pi + a (foot ahead) in th = q5 + q2 + q4
    return 2 * a


@dataclasses.dataclass(frozen=True)
class Optimum:
    """One distinct local optimum found by `multistart`.

    Attributes:
        rank: 0 for the lowest COT.
        solution: the lowest-COT solve that reached it (a `GaitSolution`).
        starts: indices of the starts that reached it.
        traits: its `GaitTraits`.
    """

    rank: int
    solution: GaitSolution
    starts: tuple
    traits: GaitTraits

    @property
    def count(self) -> int:
        return len(self.starts)

    @property
    def cot(self) -> float:
        return self.solution.cot


@dataclasses.dataclass(frozen=True)
class MultiStartResult:
    """Outcome of `multistart`.

    Attributes:
        solutions: one `GaitSolution` per start, in start order.
        optima: the distinct optima (`Optimum`), lowest COT first.
        accepted: (K,) bool, the start converged with max violation <= `VIOLATION_TOL`.
        seed, mode: the start family's seed and how the solves ran ("loop",
            "batch" or "executor").
        solve_seconds: wall time of the K solves after compilation (s); with
            an executor, of the whole run.
        compile_seconds: compilation time within the call (s; 0 when cached).
    """

    params: BipedParams
    spec: GaitSpec
    solutions: tuple
    optima: tuple
    accepted: np.ndarray
    seed: int
    mode: str
    solve_seconds: float
    compile_seconds: float

    @property
    def starts(self) -> int:
        return len(self.solutions)

    @property
    def best(self) -> Optimum | None:
        """The lowest-COT optimum, or None when no start converged."""
        return self.optima[0] if self.optima else None

    def per_start(self) -> list[dict]:
        """One JSON-ready row per start: status, iterations, COT, violation, optimum rank."""
        rank_of = {i: o.rank for o in self.optima for i in o.starts}
        return [
            {
                "start": i,
                "status": s.status,
                "converged": s.converged,
                "accepted": bool(self.accepted[i]),
                "iterations": s.iterations,
                "cot": s.cot,
                "cot_unregularised": s.cot_unregularised,
                "max_violation": s.report.max_violation,
                "optimum": rank_of.get(i),
            }
            for i, s in enumerate(self.solutions)
        ]


def trajectory_distance(a: GaitSolution, b: GaitSolution) -> float:
    """RMS over knots and joints of the difference of the joint angles (rad)."""
    return float(np.sqrt(np.mean((np.asarray(a.q) - np.asarray(b.q)) ** 2)))


def distinct_optima(
    solutions, accepted, *, cot_rtol: float = 1e-3, distance_tol: float = 0.01
) -> tuple:
    """Group the accepted solves into distinct optima, lowest COT first.

    Two solves are one optimum when their COT agree to `cot_rtol` (relative)
    and their joint paths to `distance_tol` (rad, `trajectory_distance`).
    Each group is represented by its lowest-COT member.
    """
    order = sorted(
        (i for i in range(len(solutions)) if accepted[i]), key=lambda i: solutions[i].cot
    )
    groups: list[list[int]] = []
    for i in order:
        s = solutions[i]
        for g in groups:
            r = solutions[g[0]]
            if (
                abs(s.cot - r.cot) <= cot_rtol * abs(r.cot)
                and trajectory_distance(s, r) <= distance_tol
            ):
                g.append(i)
                break
        else:
            groups.append([i])
    return tuple(
        Optimum(
            rank=k,
            solution=solutions[g[0]],
            starts=tuple(sorted(g)),
            traits=gait_traits(solutions[g[0]]),
        )
        for k, g in enumerate(groups)
    )


@dataclasses.dataclass(frozen=True)
class StartTask:
    """One start of a multi-start search as a worker process receives it.

    `params` and `guess` with NumPy leaves; `options` None for
    `solver_options(spec)` (built by the worker, so the knot structure is not
    shipped with every task); `cache_dir`: the client's persistent
    compilation cache folder, used by a worker that has none.
    """

    params: BipedParams
    spec: GaitSpec
    guess: tr.Trajectory
    continuation: Continuation
    options: nlp.SolverOptions | None = None
    cache_dir: str | None = None


def solve_start(task: StartTask) -> dict:
    """Solve one start in this process, for `jaxbiped.distributed.run_tasks`.

    Returns the `GaitSolution` (NumPy leaves) pickled into a byte array under
    ``"solution"``, with `status`, `converged`, `iterations` and `cot` beside
    it for progress and failure counts.
    """
    join_cache(task.cache_dir)
    sol = optimize(
        task.params, task.spec, task.guess, continuation=task.continuation, options=task.options
    )
    blob = pickle.dumps(sol.on_host(), protocol=pickle.HIGHEST_PROTOCOL)
    return dict(
        solution=np.frombuffer(blob, np.uint8),
        status=sol.status,
        converged=sol.converged,
        iterations=sol.iterations,
        cot=sol.cot,
    )


def _solve_on(executor, params, spec, guesses, continuation, options, say):
    from ..distributed import run_tasks

    cache = local_cache_dir()
    host = functools.partial(jax.tree_util.tree_map, np.asarray)
    tasks = [StartTask(host(params), spec, host(g), continuation, options, cache) for g in guesses]
    run = run_tasks(solve_start, tasks, executor=executor, progress=False)
    if run.errors:
        i = run.failed[0]
        raise RuntimeError(f"start {i} raised on the executor: {run.errors[i]}")
    sols = [pickle.loads(r["solution"].tobytes()) for r in run.results]
    for i, s in enumerate(sols):
        say(f"start {i + 1}/{len(sols)}: {s.message()} ({s.solve_seconds:.2f} s)")
    compile_seconds = max(
        (s.compile_seconds for s in sols if np.isfinite(s.compile_seconds)), default=0.0
    )
    return sols, run.wall_seconds, compile_seconds


def _check_mode(mode: str) -> str:
    if mode not in ("auto", "loop", "batch"):
        raise ValueError(f"mode must be 'auto', 'loop' or 'batch', got {mode!r}")
    if mode == "auto":
        return "loop" if jax.default_backend() == "cpu" else "batch"
    return mode


@functools.lru_cache(maxsize=4)
def _batched_stage(spec: GaitSpec, options: nlp.SolverOptions):
    def one(params, z, w, mult, mu, push):
        return solve_stage(params, spec, z, w, options, mult, mu, push)

    return jax.jit(jax.vmap(one, in_axes=(None, 0, None, 0, 0, 0)))


def _solve_batch(params, spec, guesses, continuation, options, say):
    K = len(guesses)
    z0 = jnp.stack([tr.flatten(g) for g in guesses])
    mult = neutral_multipliers(params, spec)
    mult0 = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (K,) + a.shape), mult)
    fn = _batched_stage(spec, options)
    key = ("multistart-batch", static_key(spec), options, K, jax.tree_util.tree_structure(params))
    compile_seconds = 0.0

    def program(z, w, m, mu, push):
        nonlocal compile_seconds
        prog = _COMPILED.get(key)
        if prog is None:
            say(f"compiling the batched stage solve, {K} starts, N={spec.knots}")
            t0 = time.perf_counter()
            prog = fn.lower(params, z, w, m, mu, push).compile()
            compile_seconds += time.perf_counter() - t0
            _COMPILED.put(key, prog)
            say(f"compiled in {compile_seconds:.1f} s")
        return functools.partial(prog, params)

    stages = continuation.stages(spec)

    def report(run):
        ok = int(np.sum(np.asarray(run.result.converged)))
        say(
            f"stage {run.stage + 1}/{len(stages)} (attempt {run.attempt + 1}, eps2={run.weights[2]:g}):"
            f" {ok}/{K} converged, {run.seconds:.2f} s"
        )

    run = run_continuation(
        program,
        z0,
        mult0,
        stages,
        continuation.attempts(options),
        cold=True,
        cold_start=(options.mu_init, options.bound_push),
        points=(K,),
        on_stage=report,
    )
    sols = []
    for j in range(K):
        took = [r for r in run.stages if r.attempt < int(run.attempts[j])]
        # the stages of the point's last attempt give its final result; the
        # earlier attempts' stages count in its iterations
        results = [jax.tree_util.tree_map(lambda a, j=j: a[j], r.result) for r in took]
        sols.append(
            build_solution(
                params,
                spec,
                results,
                [r.weights for r in took],
                wall_seconds=run.wall_seconds,
                compile_seconds=compile_seconds,
            )
        )
    return sols, run.wall_seconds, compile_seconds


def multistart(
    params: BipedParams,
    spec: GaitSpec = GaitSpec(),
    *,
    starts: int = 16,
    seed: int = 0,
    ranges: StartRanges | None = None,
    mode: str = "auto",
    continuation: Continuation | None = None,
    options: nlp.SolverOptions | None = None,
    cot_rtol: float = 1e-3,
    distance_tol: float = 0.01,
    executor: cf.Executor | None = None,
    progress: bool | Callable[[str], None] = False,
) -> MultiStartResult:
    """Solve the gait problem from `starts` starts of `start_family` and rank the optima.

    Args:
        params, spec: the problem, as for `optimize`.
        starts: K >= 1; start 0 is the default guess.
        seed: the start family's seed.
        ranges: the family's `StartRanges` (default `StartRanges()`).
        mode: "loop", "batch" or "auto" (module docstring).
        continuation, options: as for `optimize` (default `Continuation()`,
            `solver_options(spec)`), for every start.
        cot_rtol, distance_tol: when two solves are one optimum (`distinct_optima`).
        executor: a `concurrent.futures.Executor` to run the starts on, one
            task each (module docstring); with it `mode` must be "auto" or
            "loop", and `solve_seconds` is the wall time of the whole run,
            the workers' start-up and compilation included (each worker
            compiles, or loads from the persistent cache, once).
        progress: True prints one line per start (loop) or stage (batch) on
            stderr; a callable gets each line; False: silent.

    Returns:
        a `MultiStartResult`.
    """
    if not isinstance(params, BipedParams):
        raise ValueError(f"params must be a BipedParams, got {type(params).__name__}")
    if not isinstance(spec, GaitSpec):
        raise ValueError(f"spec must be a GaitSpec, got {type(spec).__name__}")
    for name, v in (("cot_rtol", cot_rtol), ("distance_tol", distance_tol)):
        if not (np.isfinite(v) and v >= 0):
            raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
    if executor is not None:
        if not isinstance(executor, cf.Executor):
            raise ValueError(
                "executor must be a concurrent.futures.Executor or None, "
                f"got {type(executor).__name__}"
            )
        if mode not in ("auto", "loop"):
            raise ValueError(f"mode must be 'auto' or 'loop' with an executor, got {mode!r}")
    mode = "executor" if executor is not None else _check_mode(mode)
    say = _reporter(progress)
    guesses = start_family(params, spec, starts, seed, ranges)
    continuation = Continuation() if continuation is None else continuation
    if mode == "executor":
        sols, wall, comp = _solve_on(executor, params, spec, guesses, continuation, options, say)
    options = solver_options(spec) if options is None else options
    if mode == "batch":
        sols, wall, comp = _solve_batch(params, spec, guesses, continuation, options, say)
    elif mode == "loop":
        sols, wall, comp = [], 0.0, 0.0
        for i, g in enumerate(guesses):
            s = optimize(params, spec, g, continuation=continuation, options=options)
            sols.append(s)
            wall += s.solve_seconds
            comp += s.compile_seconds
            say(f"start {i + 1}/{len(guesses)}: {s.message()} ({s.solve_seconds:.2f} s)")
    accepted = np.array([s.converged and s.report.max_violation <= VIOLATION_TOL for s in sols])
    optima = distinct_optima(sols, accepted, cot_rtol=cot_rtol, distance_tol=distance_tol)
    return MultiStartResult(
        params=params,
        spec=spec,
        solutions=tuple(sols),
        optima=optima,
        accepted=accepted,
        seed=int(seed),
        mode=mode,
        solve_seconds=float(wall),
        compile_seconds=float(comp),
    )
