"""Why a gait solve stalls near feasibility (docs/design.md, "Known solver weakness").

    python scripts/diagnose_stall.py [--set 3]

Solves the set without the fallback schedule, then, at the failed final
iterate: the smallest singular values of the constraint Jacobian, the
residual's component along the weakest directions, and the violation after
plain Gauss-Newton steps on the equalities (dense numpy, for diagnosis only).
"""

from __future__ import annotations

import argparse

import jax
import numpy as np

import jaxbiped  # noqa: F401  (float64)
from jaxbiped import model
from jaxbiped.gait import GaitSpec, optimize
from jaxbiped.gait import transcription as tr
from jaxbiped.gait.optimize import Continuation


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", type=int, default=3)
    a = ap.parse_args(argv)
    params, spec = model.paper_params(a.set), GaitSpec()
    sol = optimize(params, spec, continuation=Continuation(fallback_warm_mu=()))
    print(sol.message())
    data = tr.GaitData.make(params, spec)
    z = tr.flatten(sol.trajectory)

    def eq(zz):
        return np.asarray(tr.equality(zz, data, spec))

    def jac(zz):
        return np.asarray(jax.jacfwd(tr.equality)(zz, data, spec))

    c, J = eq(z), jac(z)
    U, S, _ = np.linalg.svd(J, full_matrices=False)
    print(f"equalities {c.size}, variables {z.size}; max |c| = {np.abs(c).max():.2e}")
    print("smallest singular values of dc/dz:", np.array2string(S[-5:], precision=2))
    print("residual along the weakest left singular vectors:",
          np.array2string((U.T @ c)[-5:], precision=2))
    for it in range(3):
        dz = -np.linalg.lstsq(J, c, rcond=None)[0]
        z = z + dz
        c, J = eq(z), jac(z)
        print(f"Gauss-Newton step {it + 1}: |dz| = {np.abs(dz).max():.2e}, "
              f"max |c| = {np.abs(c).max():.2e}")


if __name__ == "__main__":
    main()
