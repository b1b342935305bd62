"""Studies: gain studies of a gait (closed_loop) and batched gait sweeps (sweep)."""

from .sweep import GaitSweep as GaitSweep
from .sweep import sweep_gaits as sweep_gaits
