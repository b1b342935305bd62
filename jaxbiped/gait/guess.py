"""Default initial guess for the step optimization.

Both legs straight at the ends of the step, the hip midway between the feet:
with a = asin(d / (2 leg)), q_start = [pi + a, pi - a, 0, 0, lean] (swing foot
at (-d, 0)) and q_end = [pi - a, pi + a, 0, 0, lean] = relabel(q_start) mirrored
(swing foot at (d, 0)). In between, with s = t / T,

    q(s) = (1 - s) q_start + s q_end + sin(pi s) [0, lift/2, 0, -lift, 0]

so the swing knee flexes by up to `lift` rad (negative: human-like) while the
swing femur leads by half of that, lifting the swing foot about 10 cm at
mid-step for lift = 1. Velocities are the exact time derivative, torques
zero. The guess is symmetric: relabel(q_N) = q_0.

This guess matters: the problem has many local optima (docs/formulation.md). From
it IPOPT and jaxbiped reach COT ~0.05 for set 5, while a bent-knee guess with
a low foot lift led IPOPT to a poor optimum (COT ~0.39) on the same problem.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from ..model import BipedParams
from .spec import GaitSpec, Trajectory


def default_guess(
    params: BipedParams,
    spec: GaitSpec = GaitSpec(),
    *,
    lift: float = 1.0,
    lean: float = 0.0,
) -> Trajectory:
    """The default initial `Trajectory` for `spec` (see module docstring).

    `lift`: swing-knee flexion at mid-step (rad); `lean`: torso angle (rad,
    negative leans forward). A stride the legs cannot span still gets a guess
    (legs at their widest), so the solver can report the problem infeasible.
    """
    lengths = np.asarray(params.lengths)
    leg = float(min(lengths[0] + lengths[2], lengths[1] + lengths[3]))
    d, T = float(spec.stride), float(spec.duration)
    a = np.arcsin(min(d / (2 * leg), 0.999))
    q_start = np.array([np.pi + a, np.pi - a, 0.0, 0.0, lean])
    q_end = np.array([np.pi - a, np.pi + a, 0.0, 0.0, lean])
    bump = np.array([0.0, lift / 2, 0.0, -lift, 0.0])
    s = np.linspace(0.0, 1.0, spec.knots + 1)[:, None]
    q = (1 - s) * q_start + s * q_end + np.sin(np.pi * s) * bump
    dq = (q_end - q_start) / T + (np.pi / T) * np.cos(np.pi * s) * bump
    return Trajectory(q=jnp.asarray(q), dq=jnp.asarray(dq), u=jnp.zeros((spec.n_inputs, 4)))
