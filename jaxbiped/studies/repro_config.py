"""What `reproduce` computes: the grid of the paper's section-IV studies.

`ReproConfig.full()` is the paper's grid (N = 60, wn = 60..100 in steps of
5, five mass points per leg sweep); `ReproConfig.quick()` is a reduced grid
for CI and a first look. `expected_seconds` gives a rough time estimate
from per-unit costs measured on a 2-core machine.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json

from ..model.params import PAPER_COT, PAPER_MASS_SETS

#: Sets that the paper reports (Table I/II).
SETS = tuple(sorted(PAPER_MASS_SETS))
TOTAL_MASS = 70.0


@dataclasses.dataclass(frozen=True)
class ReproConfig:
    """The grid of one reproduction run.

    Attributes:
        knots: gait intervals N (paper 60).
        exempt: clearance-exempt knots at each end.
        gains: PFL natural frequencies wn (rad/s) for Figs. 7, 9, 10.
        energy_gains: the wn values of Fig. 8.
        energy_steps: steps walked for Fig. 8.
        warmup_steps, push_steps: steps before the fixed-point solve and after a push.
        lqr_steps: steps the TVLQR walk is given (falls are counted within them).
        femur_masses: femur masses (kg) of Fig. 12 top, tibia at `fixed_tibia`
            (the torso takes the rest of the 70 kg).
        tibia_masses: tibia masses (kg) of Fig. 12 bottom, femur at `fixed_femur`
            (the torso takes the rest).
        sweep_anchor: the paper set whose optimum warm-starts the mass sweeps.
        starts: starts of the multi-start search per paper set (`jaxbiped.gait.multistart`;
            start 0 is the single-start solve of Table II).
    """

    knots: int = 60
    exempt: int = 5
    gains: tuple = (60.0, 65.0, 70.0, 75.0, 80.0, 85.0, 90.0, 95.0, 100.0)
    energy_gains: tuple = (60.0, 80.0, 100.0)
    energy_steps: int = 5
    warmup_steps: int = 12
    push_steps: int = 12
    lqr_steps: int = 15
    femur_masses: tuple = (5.0, 6.0, 7.0, 8.0, 9.0)
    fixed_tibia: float = 3.0
    tibia_masses: tuple = (3.0, 4.0, 5.0, 6.0, 7.0)
    fixed_femur: float = 7.0
    sweep_anchor: int = 5
    starts: int = 16

    def __post_init__(self):
        if not isinstance(self.knots, int) or self.knots < 10:
            raise ValueError(f"ReproConfig.knots must be an integer >= 10, got {self.knots!r}")
        for name in ("gains", "energy_gains", "femur_masses", "tibia_masses"):
            vals = getattr(self, name)
            if len(vals) < 1 or any(not float(v) > 0 for v in vals):
                raise ValueError(
                    f"ReproConfig.{name} must be a non-empty tuple of positive numbers, "
                    f"got {vals!r}"
                )
        for name in ("energy_steps", "warmup_steps", "push_steps", "lqr_steps", "starts"):
            if not isinstance(getattr(self, name), int) or getattr(self, name) < 1:
                raise ValueError(
                    f"ReproConfig.{name} must be an integer >= 1, got {getattr(self, name)!r}"
                )
        if self.sweep_anchor not in SETS:
            raise ValueError(
                f"ReproConfig.sweep_anchor must be one of {SETS}, got {self.sweep_anchor!r}"
            )
        for m in self.femur_masses:
            _check_total(2 * m + 2 * self.fixed_tibia, "femur_masses")
        for m in self.tibia_masses:
            _check_total(2 * self.fixed_femur + 2 * m, "tibia_masses")

    @classmethod
    def full(cls) -> ReproConfig:
        """The paper's grid."""
        return cls()

    @classmethod
    def quick(cls) -> ReproConfig:
        """A reduced grid: N = 20, three gains, three mass points per sweep, short walks."""
        return cls(
            knots=20,
            exempt=2,
            gains=(60.0, 80.0, 100.0),
            energy_gains=(60.0, 100.0),
            energy_steps=3,
            warmup_steps=6,
            push_steps=6,
            lqr_steps=8,
            femur_masses=(6.0, 7.0, 8.0),
            tibia_masses=(3.0, 4.0, 5.0),
            starts=2,
        )

    def femur_sweep(self):
        """(P, 5) masses of the femur sweep (tibia and total fixed)."""
        return [_masses(m, self.fixed_tibia) for m in self.femur_masses]

    def tibia_sweep(self):
        """(P, 5) masses of the tibia sweep (femur and total fixed)."""
        return [_masses(self.fixed_femur, m) for m in self.tibia_masses]

    def key(self, *fields) -> str:
        """A short hash of the named fields (all when none), to tag saved stage results."""
        d = dataclasses.asdict(self)
        if fields:
            d = {f: d[f] for f in fields}
        return hashlib.sha1(json.dumps(d, sort_keys=True).encode()).hexdigest()[:12]


def _check_total(legs, name):
    if not legs < TOTAL_MASS:
        raise ValueError(
            f"ReproConfig.{name}: legs of {legs} kg leave no torso mass out of {TOTAL_MASS} kg"
        )


def _masses(femur, tibia):
    """Paper link order (stance femur, swing femur, stance tibia, swing tibia, torso), kg."""
    return [femur, femur, tibia, tibia, TOTAL_MASS - 2 * femur - 2 * tibia]


def paper_table():
    """{set: (masses (5,), paper COT_opt)}."""
    return {k: (list(PAPER_MASS_SETS[k]), PAPER_COT[k]) for k in SETS}


#: Rough per-unit costs (s), fitted to the full run of docs/reproduce_full (a
#: 2-core machine, one other job running): compilations are per process
#: (the closed loop's once for all sets of one N), solves and walks scale
#: roughly with N.
_COST = dict(
    compile_gait=35.0,
    gait_per_knot=0.32,
    compile_closed_loop=120.0,
    closed_loop_per_gain_knot=0.08,
    walk_compile=15.0,
    walk_step_knot=0.005,
    sweep_compile=70.0,
    sweep_point_knot=0.24,
)


def expected_seconds(cfg: ReproConfig) -> float:
    """A rough wall-time estimate (s) of `reproduce` with this grid on a 2-core machine."""
    c, n, s = _COST, cfg.knots, len(SETS)
    gaits = c["compile_gait"] + s * c["gait_per_knot"] * n
    per_gain = c["closed_loop_per_gain_knot"] * n * (cfg.warmup_steps + 3 * cfg.push_steps) / 48
    closed = c["compile_closed_loop"] + s * len(cfg.gains) * per_gain
    walks = 2 * c["walk_compile"] + c["walk_step_knot"] * n * (
        len(cfg.energy_gains) * cfg.energy_steps + cfg.lqr_steps
    )
    sweeps = c["sweep_compile"] + c["sweep_point_knot"] * n * (
        len(cfg.femur_masses) + len(cfg.tibia_masses)
    )
    # the multi-start search: every start solved, about half of them distinct optima
    multi = s * cfg.starts * c["gait_per_knot"] * n + c["compile_closed_loop"]
    multi += s * max(1, cfg.starts // 2) * len(cfg.gains) * per_gain
    return gaits + closed + walks + sweeps + multi
