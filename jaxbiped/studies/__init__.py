"""Studies: gain studies of a gait (closed_loop), push margins (push_margin), batched
gait sweeps (sweep), the paper's section IV reproduced with its report (reproduce)."""

from .push_margin import PushMargins as PushMargins
from .push_margin import push_margins as push_margins
from .repro_config import ReproConfig as ReproConfig
from .reproduce import reproduce as reproduce
from .sweep import GaitSweep as GaitSweep
from .sweep import sweep_gaits as sweep_gaits
