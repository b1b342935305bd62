"""Gait optimization by direct collocation (paper section III-A)."""

from .guess import default_guess as default_guess
from .spec import GaitSpec as GaitSpec
from .spec import Trajectory as Trajectory
from .transcription import GaitData as GaitData
