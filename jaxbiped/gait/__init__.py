"""Gait optimization by direct collocation (paper section III-A)."""

from .continuation import CONTINUATIONS as CONTINUATIONS
from .continuation import Continuation as Continuation
from .guess import default_guess as default_guess
from .multistart import GaitTraits as GaitTraits
from .multistart import MultiStartResult as MultiStartResult
from .multistart import Optimum as Optimum
from .multistart import StartTask as StartTask
from .multistart import distinct_optima as distinct_optima
from .multistart import gait_traits as gait_traits
from .multistart import multistart as multistart
from .multistart import solve_start as solve_start
from .optimize import optimize as optimize
from .optimize import solver_options as solver_options
from .solution import ConstraintReport as ConstraintReport
from .solution import GaitSolution as GaitSolution
from .spec import GaitSpec as GaitSpec
from .spec import Trajectory as Trajectory
from .starts import StartRanges as StartRanges
from .starts import start_family as start_family
from .transcription import GaitData as GaitData
