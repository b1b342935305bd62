"""The interior-point loop: one ``lax.while_loop`` over `IterateState`.

Each pass evaluates the iterate (`iterate`), updates the barrier
parameter (`barrier`, resetting the filter when it changes), tests
termination (`termination`) and, unless the solve stops, takes a
step (`step`).  The loop stops in the pass that evaluated the final
iterate, so the reported multipliers and measures belong to it and no
second copy of the derivative code is compiled for the report.

Under ``vmap`` the expensive branches (Hessian, step, the KKT solve of a
trial) are `any_cond`s, which stay branches for the batch, and members that
are done idle through the step.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
from jax import lax

from .. import _batching
from .._results import Status
from .barrier import barrier_floor, update_barrier
from .initialisation import initial_state
from .iterate import evaluate_iterate
from .output import print_header, print_row, record_row, to_result
from .problem import DTYPE, make_problem
from .step import take_step
from .termination import acceptable_count, stop_status


def solve(spec, opt, x0, lower, upper, init, args, mu_init=None, bound_push=None):
    """Run the interior-point loop.  Returns a `Result`.

    ``spec`` has ``fun, constraints, n, m_eq, m_in``; ``init`` is ``None``
    or a `Multipliers` (warm start).  ``mu_init`` /
    ``bound_push``: traced overrides of the options' values (None: use the
    options).  No derivatives flow through here.
    """
    x0 = jnp.asarray(x0, DTYPE)
    lower = jnp.asarray(lower, DTYPE)
    upper = jnp.asarray(upper, DTYPE)
    problem = make_problem(spec, args, lower, upper, opt.feas_tol)
    start, st0 = initial_state(problem, opt, x0, init, mu_init, bound_push)

    def body(st):
        st, info = evaluate_iterate(problem, start, opt, st)
        est = st.estimate_y
        st = dataclasses.replace(st, kkt_error=info.kkt_error, dual_inf=info.dual_inf)
        if opt.verbose:
            lax.cond(est, lambda: None, lambda: print_row(st, info))
        if opt.history:
            # a multiplier estimate prints no row and records none
            st = dataclasses.replace(
                st, history=lax.cond(est, lambda: st.history, lambda: record_row(st, info))
            )
        mu_new = update_barrier(st.mu, info.measures.error, opt, st.obj_scale)
        mu_new = jnp.where(st.in_restoration | est, st.mu, mu_new)
        changed = mu_new < st.mu
        run = acceptable_count(
            st.acceptable_count,
            info.acceptable,
            st.mu <= barrier_floor(opt, st.obj_scale),
            ~(st.in_restoration | est),
        )
        st = dataclasses.replace(
            st, mu=mu_new, filter=st.filter.reset_where(changed), acceptable_count=run
        )
        stop = stop_status(info.converged, info.finite, st.z, st.iteration, opt, run)
        # a multiplier estimate's iteration only estimates: the next one,
        # with those multipliers, tests for convergence and failure
        stop = jnp.where(est, Status.RUNNING, stop)
        done = stop != Status.RUNNING

        def advance():
            new = take_step(problem, opt, st, info, mu_new, done)
            return dataclasses.replace(
                new, iteration=jnp.where(est, st.iteration, st.iteration + 1)
            )

        # The last pass of every solve (converged or stopped) takes no step:
        # skip its factorisation, solve and line search (a warm re-solve of
        # 1-6 iterations spent one of its 2-7 of each there).  Under vmap
        # `advance` runs for every member while any is running (`any_cond`,
        # which, unlike a cond turned select, leaves constants unbatched), and
        # its result is discarded for members that are done: `done` tells its
        # loops to stop after one pass, or a finished member's line search (on
        # a zero Hessian, see `iterate`) would backtrack up to 60 times and
        # hold the whole batch.
        out = _batching.any_cond(~done, advance, lambda: st)
        return dataclasses.replace(out, status=jnp.where(done, stop, out.status))

    if opt.verbose:
        print_header()
    st = lax.while_loop(lambda s: s.status == Status.RUNNING, body, st0)
    return to_result(problem, st)
