"""Continuation: the stage schedule of the gait solves, and the engine that runs it.

The sharp COT with eps^2 = 0.01 is hard to reach from a rough guess, so a
solve runs a sequence of stages, each warm-started (primal and dual) from the
last: the u^2 cost, then the COT with eps^2 = 1, 0.3, 0.1, 0.03, down to the
spec's eps^2 (docs/formulation.md, section 2). If the final stage fails, the
whole schedule runs again from the same start with a more interior barrier
(`Continuation.fallback_warm_mu`).

`run_continuation` is that loop, shared by `optimize` (one problem) and
`sweep_gaits` (a batch of P problems with a leading points axis): the caller
supplies the compiled stage solve and, for a batch, how its arrays are placed
on the devices. Every point keeps its own outcome: a fallback run reruns only
for the points whose last run failed, and their iterations add up.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from .. import nlp
from .spec import GaitSpec


class Continuation(eqx.Module):
    """Stage schedule of `optimize` and `sweep_gaits`.

    Attributes:
        eps2: the eps^2 values of the COT stages, ending at the spec's eps^2
            (values below it are dropped; it is appended if missing).
        start_with_u2: solve the u^2 cost first (ignored when the spec's cost is u^2).
        warm_mu: the barrier parameter a warm-started stage starts from.
        warm_push: the relative bound push of the first attempt's warm-started
            stages (None: `SolverOptions.warm_start_bound_push`; fallback attempts
            always use that).
        fallback_warm_mu: if the final stage fails, the whole schedule is run
            again from the same start with each of these `warm_mu` values in turn,
            until one ends converged. Every attempt's stages are reported and their
            iterations count. (A more interior restart of each stage takes another
            path past the near-feasible stalls of `docs/solver.md`; retrying only
            the final stage from its failed iterate did not help.)
    """

    eps2: tuple = eqx.field(default=(1.0, 0.3, 0.1, 0.03), static=True)
    start_with_u2: bool = eqx.field(default=True, static=True)
    warm_mu: float = eqx.field(default=1e-4, static=True)
    fallback_warm_mu: tuple = eqx.field(default=(1e-2,), static=True)
    warm_push: float | None = eqx.field(default=None, static=True)

    def attempts(self, options: nlp.SolverOptions):
        """[(warm_mu, warm_push)] of each run of the schedule: the first, then one
        per fallback barrier (with `options.warm_start_bound_push`)."""
        first = options.warm_start_bound_push if self.warm_push is None else self.warm_push
        return [(self.warm_mu, first)] + [
            (mu, options.warm_start_bound_push) for mu in self.fallback_warm_mu
        ]

    def stages(self, spec: GaitSpec):
        """[(a, b, eps2)] weights of the u^2 and COT terms per stage."""
        if spec.cost == "u2":
            return [(1.0, 0.0, float(spec.eps2))]
        target = float(spec.eps2)
        out = [(1.0, 0.0, target)] if self.start_with_u2 else []
        out += [(0.0, 1.0, float(e)) for e in self.eps2 if float(e) > target]
        return out + [(0.0, 1.0, target)]


#: One stage at the spec's cost, no fallback.
NO_CONTINUATION = Continuation(eps2=(), start_with_u2=False, fallback_warm_mu=())

#: `optimize`'s default for a re-solve from a `GaitSolution`: one stage started
#: close to the optimum (barrier 1e-8, one step above the final 1e-9, and bound
#: push 1e-8), falling back to the ordinary warm settings and then to a more
#: interior restart if that fails. The retired experiment `warm_barrier`
#: (docs/solver.md, "Warm re-solve start barrier") chose 1e-8: on
#: its 32-point mass sweep it took the fewest iterations in all and the smallest
#: largest count (what a vmapped batch waits for), against 1e-5 to 1e-9. From a
#: start far from the new optimum the small barrier can end in a different local
#: optimum than the default warm settings would; pass
#: `continuation=NO_CONTINUATION` to avoid it.
WARM_RESOLVE = Continuation(
    eps2=(), start_with_u2=False, warm_mu=1e-8, warm_push=1e-8, fallback_warm_mu=(1e-4, 1e-2)
)

#: Named schedules of a cold solve (`jaxbiped optimize --continuation NAME`):
#: "default" (u^2, then COT with eps^2 = 1, 0.3, 0.1, 0.03), "soft" (COT from
#: eps^2 = 10 and 3 before 1) and "no-u2" (the default's COT stages alone).
#: `benchmarks/continuation_schedules.py` measures them against each other.
CONTINUATIONS = {
    "default": Continuation(),
    "soft": Continuation(eps2=(10.0, 3.0, 1.0, 0.3, 0.1, 0.03)),
    "no-u2": Continuation(start_with_u2=False),
}


@dataclasses.dataclass(frozen=True)
class StageRun:
    """One stage solve of `run_continuation`.

    `attempt` indexes `Continuation.attempts` (0: the first run, k: the k-th
    fallback barrier), `stage` the stage list; `weights` (a, b, eps2);
    `warm_mu` the attempt's barrier; `result` the solve's `nlp.Result`
    (with the points axis for a batch); `seconds` its wall time.
    """

    attempt: int
    stage: int
    weights: tuple
    warm_mu: float
    result: nlp.Result
    seconds: float


@dataclasses.dataclass(frozen=True)
class ContinuationRun:
    """Outcome of `run_continuation`, per point (shape `()` for one problem, `(P,)` for a batch).

    `result`: the `nlp.Result` of the last attempt each point took;
    `iterations`: all stages of every attempt the point took; `attempts`:
    runs of the schedule the point took (1: its first run converged);
    `stages`: every stage solve in order (`StageRun`); `wall_seconds`: their
    summed wall time.
    """

    result: nlp.Result
    iterations: np.ndarray
    attempts: np.ndarray
    stages: tuple
    wall_seconds: float


def _where_points(mask, new, old):
    """Per point (the leading axes of `mask`), `new` where `mask` holds, else `old` (pytrees)."""
    sel = jnp.asarray(mask)
    return jax.tree_util.tree_map(
        lambda a, b: jnp.where(sel.reshape(sel.shape + (1,) * (a.ndim - sel.ndim)), a, b), new, old
    )


def _same_place(tree, points: bool):
    return tree


def run_continuation(
    program: Callable,
    z0,
    multipliers0: nlp.Multipliers,
    stages,
    attempts,
    *,
    cold: bool,
    cold_start: tuple[float, float],
    points: tuple = (),
    place: Callable = _same_place,
    on_stage: Callable[[StageRun], None] | None = None,
) -> ContinuationRun:
    """Run the stages of each attempt until every point has converged or the attempts are spent.

    Args:
        program: `program(z, w, mult, mu, push)` returns the compiled stage
            solve to call with those arguments (the caller compiles it on the
            first call and caches it), which returns an `nlp.Result`.
        z0: the start (n,), or (P, n) for a batch.
        multipliers0: the start's multipliers (neutral ones for a cold start).
        stages: [(a, b, eps2)] (`Continuation.stages`).
        attempts: [(warm_mu, warm_push)] (`Continuation.attempts`).
        cold: the first stage starts cold, with `cold_start` = (mu_init,
            bound_push); warm-started stages use their attempt's values.
        points: the batch shape of the barrier and push arrays (`()` for one problem).
        place: `place(tree, per_point)` puts arrays on the devices: per point
            (sharded along the points axis) or replicated (the weights).
        on_stage: called with each `StageRun` as it finishes.

    Returns:
        A `ContinuationRun`.

    A fallback run restarts from `z0` for the points whose last run failed.
    With one stage, the points already converged are parked at their own
    optimum (with the first attempt's barrier and push, so they stop at
    once) and a batch runs only as long as its failed points; a longer
    schedule's stages differ from its last, so there the whole batch reruns
    from the start and the converged points keep their first result.
    """
    res, iters, tries, log = None, np.zeros(points, int), np.zeros(points, int), []
    for attempt, (warm_mu, warm_push) in enumerate(attempts):
        failed = None if res is None else ~np.asarray(res.converged)
        if failed is not None and not failed.any():
            break
        z, mult, n_it = z0, multipliers0, np.zeros(points, int)
        park = failed is not None and len(stages) == 1
        if park:
            z, mult = place(
                _where_points(failed, (z0, multipliers0), (res.x, res.multipliers)), True
            )
        for s, (a, b, e2) in enumerate(stages):
            first_cold = s == 0 and cold
            w = place(jnp.array([a, b, e2], float), False)
            mu = np.full(points, cold_start[0] if first_cold else warm_mu, float)
            push = np.full(points, cold_start[1] if first_cold else warm_push, float)
            if park:
                mu = np.where(failed, mu, attempts[0][0])
                push = np.where(failed, push, attempts[0][1])
            mu, push = place((jnp.asarray(mu), jnp.asarray(push)), True)
            solve = program(z, w, mult, mu, push)
            t0 = time.perf_counter()
            r = jax.block_until_ready(solve(z, w, mult, mu, push))
            log.append(
                StageRun(
                    attempt=attempt,
                    stage=s,
                    weights=(a, b, e2),
                    warm_mu=warm_mu,
                    result=r,
                    seconds=time.perf_counter() - t0,
                )
            )
            if on_stage is not None:
                on_stage(log[-1])
            n_it = n_it + np.asarray(r.iterations)
            z, mult = r.x, r.multipliers
        if failed is None:
            res, iters, tries = r, n_it, np.ones(points, int)
        else:
            res = _where_points(failed, r, res)
            iters = iters + np.where(failed, n_it, 0)
            tries = np.where(failed, attempt + 1, tries)
    return ContinuationRun(
        result=res,
        iterations=iters,
        attempts=tries,
        stages=tuple(log),
        wall_seconds=float(sum(run.seconds for run in log)),
    )
