"""Feedback controllers for the closed-loop simulation."""

from .lqr import TVLQR as TVLQR
from .lqr import care as care
from .pfl import PFL as PFL
from .pfl import S_MATRIX as S_MATRIX
from .pfl import FeedForward as FeedForward
from .pfl import Passive as Passive
from .reference import Reference as Reference
