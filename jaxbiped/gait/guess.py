"""Default initial guess for the step optimization.

The hip moves at constant height `hip_height` from x = -d/2 to x = +d/2 while
the swing foot travels from (-d, 0) to (d, 0) on a half-sine arc of height
`lift`; both legs follow by two-link inverse kinematics with the knees flexed
forward (negative knee angle); the torso holds the angle `lean`. Velocities
are the exact time derivative of that path (autodiff), torques are zero. The
guess is symmetric, so the relabelled last configuration equals the first.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from ..model import BipedParams
from .spec import GaitSpec, Trajectory


def _leg_ik(hip, foot, L_femur, L_tibia):
    """Absolute femur and tibia angles (rad) placing the foot; knee flexed forward."""
    r = foot - hip
    dist = jnp.sqrt(r[0] ** 2 + r[1] ** 2)
    # e(phi) = r / |r|; angles in [0, 2 pi) so a down-pointing leg is near pi
    phi = jnp.mod(jnp.arctan2(-r[0], r[1]), 2 * jnp.pi)
    alpha = jnp.arccos((L_femur**2 + dist**2 - L_tibia**2) / (2 * L_femur * dist))
    beta = jnp.arccos((L_femur**2 + L_tibia**2 - dist**2) / (2 * L_femur * L_tibia))
    # knee ahead of the hip-foot line: a down-pointing link turns towards +x
    # counter-clockwise, and the knee angle is then negative (FORMULATION.md)
    th_femur = phi + alpha
    return th_femur, th_femur - (jnp.pi - beta)


def _posture(s, d, hip_height, lift, lengths, lean):
    """q (5,) at phase s in [0, 1]."""
    hip = jnp.stack([-0.5 * d + d * s, hip_height])
    swing = jnp.stack([-d + 2 * d * s, lift * jnp.sin(jnp.pi * s)])
    th1, th3 = _leg_ik(hip, jnp.zeros(2), lengths[0], lengths[2])
    th2, th4 = _leg_ik(hip, swing, lengths[1], lengths[3])
    return jnp.stack([th1 - lean, th2 - lean, th3 - th1, th4 - th2, lean + 0.0 * s])


def default_guess(
    params: BipedParams,
    spec: GaitSpec = GaitSpec(),
    *,
    hip_height: float | None = None,
    lift: float = 0.06,
    lean: float = 0.0,
) -> Trajectory:
    """The default initial `Trajectory` for `spec` (see module docstring).

    `hip_height` (m) defaults to 92% of the leg length; `lift` is the swing-foot
    apex (m); `lean` the torso angle (rad, negative leans forward).
    """
    lengths = np.asarray(params.lengths)
    d, T = float(spec.stride), float(spec.duration)
    if hip_height is None:
        hip_height = 0.92 * float(lengths[0] + lengths[2])
    reach = np.hypot(d / 2, hip_height)
    if reach >= min(lengths[0] + lengths[2], lengths[1] + lengths[3]):
        raise ValueError(
            f"initial guess: a leg cannot reach a foot {d / 2} m from the hip at "
            f"hip_height={hip_height:.3f} m; lower hip_height or the stride"
        )
    s = jnp.linspace(0.0, 1.0, spec.knots + 1)
    path = jax.vmap(lambda si: jax.jvp(
        lambda x: _posture(x, d, hip_height, lift, lengths, lean), (si,), (jnp.ones(()),)
    ))
    q, dq_ds = path(s)
    return Trajectory(q=q, dq=dq_ds / T, u=jnp.zeros((spec.n_inputs, 4)))
