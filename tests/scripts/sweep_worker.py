"""Subprocess side of tests/test_sweep.py (runs with its own XLA_FLAGS).

usage: sweep_worker.py batched OUT_JSON   (needs 2 host devices)
       sweep_worker.py resumable OUT_DIR
"""

import dataclasses
import json
import sys

import jax
import numpy as np

import jaxbiped as jb
from jaxbiped.gait.optimize import NO_CONTINUATION, Continuation
from jaxbiped.model import PAPER_MASS_SETS
from jaxbiped.studies import sweep as sweep_module
from jaxbiped.studies.sweep import sweep_gaits

SPEC = jb.GaitSpec(knots=12, exempt=2)
SET5 = np.array(PAPER_MASS_SETS[5], float)
# torso mass moved into the tibias and back: neighbours of set 5
NEAR = np.array([SET5 + [0.3, 0, 0, 0.3, -0.6], SET5 + [-0.3, 0, 0, -0.3, 0.6]])
RESUME = np.array(
    [PAPER_MASS_SETS[5], PAPER_MASS_SETS[2], PAPER_MASS_SETS[1], PAPER_MASS_SETS[4], SET5 * 1.1],
    float,
)

if __name__ == "__main__":
    mode, out = sys.argv[1], sys.argv[2]
    if mode == "batched":
        assert len(jax.devices()) == 2, jax.devices()
        base = jb.optimize(jb.from_masses(SET5), SPEC)
        # one vmapped batch of two, laid out over two devices or on one
        sharded = sweep_gaits(NEAR, SPEC, init=base, vectorize=True, progress=False)
        single = sweep_gaits(
            NEAR, SPEC, init=base, devices=jax.devices()[:1], vectorize=True, progress=False
        )
        # one point per device, unbatched (shard_map): the default for chunk = 2 here
        per_device = sweep_gaits(NEAR, SPEC, init=base, progress=False)
        # the sweep's own schedule (one warm stage, barrier 1e-4), not optimize's
        # default for a re-solve (WARM_RESOLVE: barrier 1e-8 and fallbacks),
        # whose path can end at another local optimum
        separate = [
            jb.optimize(jb.from_masses(m), SPEC, init=base, continuation=NO_CONTINUATION)
            for m in NEAR
        ]
        # a far point with a tight iteration limit: must come back marked failed
        opts = dataclasses.replace(jb.gait.solver_options(SPEC), max_iter=3)
        capped = sweep_gaits(
            np.array([SET5, PAPER_MASS_SETS[1]]), SPEC, init=base, options=opts, progress=False
        )
        # the same with a fallback barrier: the far point fails both runs,
        # while set 5, converged in the first, is parked for the second
        two_runs = Continuation(
            eps2=(), start_with_u2=False, warm_mu=1e-8, warm_push=1e-8, fallback_warm_mu=(1e-4,)
        )
        one_run = dataclasses.replace(two_runs, fallback_warm_mu=())
        parked = [
            sweep_gaits(
                np.array([SET5, PAPER_MASS_SETS[1]]),
                SPEC,
                init=base,
                options=opts,
                continuation=one_run,
                progress=False,
            )
        ]
        # the two-run sweep with every call of the compiled solve recorded:
        # where each point starts each run, and what it takes
        calls = []

        class Recording:
            def __init__(self, programs):
                self.programs = programs

            def put(self, key, program):
                self.programs.put(key, program)

            def get(self, key):
                fn = self.programs.get(key)
                if fn is None:
                    return None

                def record(pb, z, w, mult, mu, push):
                    r = fn(pb, z, w, mult, mu, push)
                    calls.append(
                        dict(
                            z=np.asarray(z),
                            mu=np.asarray(mu),
                            x=np.asarray(r.x),
                            iterations=np.asarray(r.iterations),
                            converged=np.asarray(r.converged),
                        )
                    )
                    return r

                return record

        compiled = sweep_module._COMPILED
        sweep_module._COMPILED = Recording(compiled)
        try:
            parked.append(
                sweep_gaits(
                    np.array([SET5, PAPER_MASS_SETS[1]]),
                    SPEC,
                    init=base,
                    options=opts,
                    continuation=two_runs,
                    progress=False,
                )
            )
        finally:
            sweep_module._COMPILED = compiled
        z_init = np.asarray(jb.gait.transcription.flatten(base.trajectory))
        runs = [
            dict(
                mu=c["mu"].tolist(),
                iterations=c["iterations"].tolist(),
                converged=c["converged"].tolist(),
                starts_at_init=[bool(np.array_equal(zi, z_init)) for zi in c["z"]],
                starts_at_previous_x=[
                    bool(i and np.array_equal(c["z"][j], calls[i - 1]["x"][j]))
                    for j in range(len(c["z"]))
                ],
            )
            for i, c in enumerate(calls)
        ]
        # each batched trajectory's largest constraint violation under its own
        # masses and under the other point's: a batch that mixed up its
        # points' parameters would be infeasible for its own
        from jaxbiped.gait import transcription as tr

        def violation(i, masses):
            traj = jb.Trajectory(q=sharded.q[i], dq=sharded.dq[i], u=sharded.u[i])
            data = tr.GaitData.make(jb.from_masses(masses), SPEC)
            return float(tr.max_violation_all(traj, data, SPEC))

        own = [violation(i, NEAR[i]) for i in range(len(NEAR))]
        other = [violation(i, NEAR[1 - i]) for i in range(len(NEAR))]
        json.dump(
            dict(
                base=dict(status=base.status, iterations=base.iterations, cot=base.cot),
                violation_own=own,
                violation_other=other,
                sharded=sharded.rows(),
                single=single.rows(),
                per_device=per_device.rows(),
                separate=[
                    dict(status=s.status, iterations=s.iterations, cot=s.cot, q=s.q.tolist())
                    for s in separate
                ],
                sharded_q=sharded.q.tolist(),
                capped=capped.rows(),
                parked=[p.rows() for p in parked],
                parked_q=[p.q.tolist() for p in parked],
                parked_runs=runs,
            ),
            open(out, "w"),
        )
    elif mode == "resumable":
        sweep_gaits(RESUME, SPEC, chunk=1, out_dir=out, progress=True)
