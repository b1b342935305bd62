"""Gait optimization by direct collocation (paper section III-A)."""

from .continuation import Continuation as Continuation
from .guess import default_guess as default_guess
from .optimize import optimize as optimize
from .optimize import solver_options as solver_options
from .solution import ConstraintReport as ConstraintReport
from .solution import GaitSolution as GaitSolution
from .spec import GaitSpec as GaitSpec
from .spec import Trajectory as Trajectory
from .transcription import GaitData as GaitData
