"""A seeded family of qualitatively different initial guesses for the gait NLP.

The gait problem has many local optima, and the start decides which one a
solve reaches (`docs/formulation.md`). `start_family` gives K starts that
differ in the features that separate those optima, not K copies of one guess
with noise. Start 0 is always `default_guess(params, spec)`. Start i >= 1 is
the default guess's construction (both feet on the ground at the ends of the
step, the hip midway, a sine bump of the swing leg in between) with these
shape parameters, drawn from the ranges of `StartRanges`:

- `knee`: flexion of both knees throughout the step, rad (0 straight; the knee
  angle becomes -knee and the femur turns by knee/2 so the foot stays under
  the hip's bisector; the stride angle is recomputed for the shorter leg);
- `lift`: the swing knee's extra flexion at the apex, rad (the swing foot's
  apex height: about 10 cm per rad);
- `apex`: when in the step the swing apex happens, as a fraction of T (in
  [0.3, 0.7]: the bump is sin(pi w(s)) with a smooth monotone warp w);
- `lean`: torso angle, rad (negative leans forward); the femurs, which are
  measured from the torso, turn with it so the legs keep their place;
- `pace`: how unevenly the legs progress: s -> s + pace sin(2 pi s) / (2 pi),
  so the hip moves faster early in the step (pace > 0) or late (pace < 0);
  it changes the forward velocity profile at a fixed stride and duration;
- smooth random perturbations of every joint path: sum_{j=1..3} c_ij sin(j pi s)
  with c_ij ~ N(0, (perturbation / j)^2), zero at both ends of the step.

The five shape parameters come from a Halton sequence (bases 2, 3, 5, 7, 11)
at index i, shifted by a seed-dependent random offset modulo 1 (a
Cranley-Patterson rotation), so that the first K starts cover the ranges
evenly for every K, start i is the same whatever K is, and another seed gives
another, equally even, family. The perturbation coefficients come from
`numpy.random.default_rng((seed, i))`. Velocities are the exact time
derivative of the joint paths and the torques are zero, as in the default
guess.
"""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp
import numpy as np

from ..model import BipedParams
from .guess import default_guess
from .spec import GaitSpec, Trajectory

_PRIMES = (2, 3, 5, 7, 11)


@dataclasses.dataclass(frozen=True)
class StartRanges:
    """Ranges (low, high) of the start family's shape parameters (module docstring)."""

    knee: tuple = (0.0, 0.6)
    lift: tuple = (0.4, 1.6)
    apex: tuple = (0.35, 0.65)
    lean: tuple = (-0.3, 0.15)
    pace: tuple = (-0.25, 0.25)
    perturbation: float = 0.1

    def __post_init__(self):
        for f in ("knee", "lift", "apex", "lean", "pace"):
            lo, hi = getattr(self, f)
            if not (np.isfinite(lo) and np.isfinite(hi) and lo <= hi):
                raise ValueError(f"StartRanges.{f} must be a finite (low, high), got {(lo, hi)}")
        if not 0.3 <= self.apex[0] <= self.apex[1] <= 0.7:
            raise ValueError(f"StartRanges.apex must lie inside [0.3, 0.7], got {self.apex}")
        if not (np.isfinite(self.perturbation) and self.perturbation >= 0):
            raise ValueError(f"StartRanges.perturbation must be >= 0, got {self.perturbation}")


def _radical_inverse(i: int, base: int) -> float:
    f, r = 1.0, 0.0
    while i > 0:
        f /= base
        r += f * (i % base)
        i //= base
    return r


def start_shape(i: int, seed: int = 0, ranges: StartRanges | None = None) -> dict:
    """The shape parameters of start `i` >= 1 (a dict of the module docstring's names)."""
    ranges = StartRanges() if ranges is None else ranges
    shift = np.random.default_rng((seed, 0)).random(len(_PRIMES))
    u = [(_radical_inverse(i, b) + s) % 1.0 for b, s in zip(_PRIMES, shift, strict=True)]
    names = ("knee", "lift", "apex", "lean", "pace")
    out = {}
    for name, x in zip(names, u, strict=True):
        lo, hi = getattr(ranges, name)
        out[name] = float(lo + (hi - lo) * x)
    return out


def shaped_guess(
    params: BipedParams,
    spec: GaitSpec,
    *,
    knee: float = 0.0,
    lift: float = 1.0,
    apex: float = 0.5,
    lean: float = 0.0,
    pace: float = 0.0,
    modes: np.ndarray | None = None,
) -> Trajectory:
    """One guess of the family with the given shape (module docstring).

    `modes`: (3, 5) amplitudes (rad) of sin(j pi s), j = 1..3, per joint, or None.
    """
    lengths = np.asarray(params.lengths)
    # leg length hip -> foot with the knee flexed by `knee` (law of cosines)
    legs = [
        np.sqrt(lf**2 + lt**2 + 2 * lf * lt * np.cos(knee))
        for lf, lt in ((lengths[0], lengths[2]), (lengths[1], lengths[3]))
    ]
    leg = float(min(legs))
    d, T = float(spec.stride), float(spec.duration)
    a = np.arcsin(min(d / (2 * leg), 0.999))
    bend = np.array([knee / 2, knee / 2, -knee, -knee, 0.0])
    tilt = np.array([-lean, -lean, 0.0, 0.0, lean])
    q_start = np.array([np.pi + a, np.pi - a, 0.0, 0.0, 0.0]) + bend + tilt
    q_end = np.array([np.pi - a, np.pi + a, 0.0, 0.0, 0.0]) + bend + tilt
    bump = np.array([0.0, lift / 2, 0.0, -lift, 0.0])
    # a smooth, monotone warp w(s) = s + beta s (1 - s) with w(apex) = 1/2, so
    # that sin(pi w(s)) peaks at s = apex (|beta| < 1 for apex in [0.3, 0.7])
    beta = (0.5 - apex) / (apex * (1 - apex))
    modes = np.zeros((3, 5)) if modes is None else np.asarray(modes, float)
    if modes.shape != (3, 5):
        raise ValueError(f"modes must have shape (3, 5), got {modes.shape}")

    def path(s):
        s = np.asarray(s, float)[:, None]
        p = s + pace * np.sin(2 * np.pi * s) / (2 * np.pi)
        j = np.arange(1, 4)[None, :]
        wiggle = np.sin(np.pi * j * s) @ modes
        w = s + beta * s * (1 - s)
        return (1 - p) * q_start + p * q_end + np.sin(np.pi * w) * bump + wiggle

    s = np.linspace(0.0, 1.0, spec.knots + 1)
    q = path(s)
    # d/ds by differences of the closed form (one-sided at the ends)
    h = 1e-6
    lo, hi = np.clip(s - h, 0.0, 1.0), np.clip(s + h, 0.0, 1.0)
    dq = (path(hi) - path(lo)) / (hi - lo)[:, None] / T
    return Trajectory(q=jnp.asarray(q), dq=jnp.asarray(dq), u=jnp.zeros((spec.n_inputs, 4)))


def start_family(
    params: BipedParams,
    spec: GaitSpec = GaitSpec(),
    starts: int = 16,
    seed: int = 0,
    ranges: StartRanges | None = None,
) -> list[Trajectory]:
    """`starts` initial guesses: start 0 the default guess, then the seeded family.

    Returns a list of `Trajectory` (q, dq (N+1, 5); u (N, 4)).
    """
    if isinstance(starts, bool) or not isinstance(starts, (int, np.integer)) or starts < 1:
        raise ValueError(f"starts must be an integer >= 1, got {starts!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be an integer >= 0, got {seed!r}")
    ranges = StartRanges() if ranges is None else ranges
    out = [default_guess(params, spec)]
    for i in range(1, int(starts)):
        shape = start_shape(i, int(seed), ranges)
        modes = np.random.default_rng((int(seed), i)).normal(size=(3, 5))
        modes *= ranges.perturbation / np.arange(1, 4)[:, None]
        out.append(shaped_guess(params, spec, modes=modes, **shape))
    return out
