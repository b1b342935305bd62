"""jaxbiped: differentiable gait optimization for the planar 5-link biped.

Importing the package switches JAX to float64 (``jax_enable_x64``): the NLP
solver and the 1e-9 simulations need double precision. This is the package's
only global side effect.
"""

from importlib import metadata as _metadata

import jax as _jax

_jax.config.update("jax_enable_x64", True)

from . import codesign as codesign  # noqa: E402  (the module; codesign.codesign is the optimizer)
from . import control as control  # noqa: E402
from . import distributed as distributed  # noqa: E402
from . import gait as gait  # noqa: E402
from . import model as model  # noqa: E402
from . import nlp as nlp  # noqa: E402
from . import simulate as simulate  # noqa: E402
from . import stability as stability  # noqa: E402
from .cache import clear_caches as clear_caches  # noqa: E402
from .cache import enable_compilation_cache as enable_compilation_cache  # noqa: E402
from .codesign import CodesignOptions as CodesignOptions  # noqa: E402
from .codesign import CodesignResult as CodesignResult  # noqa: E402
from .codesign import DesignBounds as DesignBounds  # noqa: E402
from .codesign import DesignMetrics as DesignMetrics  # noqa: E402
from .codesign import Objective as Objective  # noqa: E402
from .codesign import Stability as Stability  # noqa: E402
from .codesign import StableGait as StableGait  # noqa: E402
from .codesign import closed_loop_metrics as closed_loop_metrics  # noqa: E402
from .codesign import design_metrics as design_metrics  # noqa: E402
from .codesign import lambda_and_gradient as lambda_and_gradient  # noqa: E402
from .codesign import optimal_cot as optimal_cot  # noqa: E402
from .codesign import optimal_cot_gradient as optimal_cot_gradient  # noqa: E402
from .codesign import optimize_stable as optimize_stable  # noqa: E402
from .codesign import pareto_front as pareto_front  # noqa: E402
from .control import PFL as PFL  # noqa: E402
from .control import TVLQR as TVLQR  # noqa: E402
from .control import Reference as Reference  # noqa: E402
from .distributed import local_pool as local_pool  # noqa: E402
from .distributed import run_tasks as run_tasks  # noqa: E402
from .gait import GaitSolution as GaitSolution  # noqa: E402
from .gait import GaitSpec as GaitSpec  # noqa: E402
from .gait import MultiStartResult as MultiStartResult  # noqa: E402
from .gait import Trajectory as Trajectory  # noqa: E402
from .gait import default_guess as default_guess  # noqa: E402
from .gait import multistart as multistart  # noqa: E402
from .gait import optimize as optimize  # noqa: E402
from .model import BipedParams as BipedParams  # noqa: E402
from .model import from_masses as from_masses  # noqa: E402
from .model import paper_params as paper_params  # noqa: E402
from .nlp import SolverOptions as SolverOptions  # noqa: E402
from .nlp import minimize as minimize  # noqa: E402
from .simulate import SimOptions as SimOptions  # noqa: E402
from .simulate import StepResult as StepResult  # noqa: E402
from .simulate import simulate_step as simulate_step  # noqa: E402
from .simulate import walk as walk  # noqa: E402
from .stability import PoincareResult as PoincareResult  # noqa: E402
from .stability import fixed_point as fixed_point  # noqa: E402
from .studies import GaitSweep as GaitSweep  # noqa: E402
from .studies import ReproConfig as ReproConfig  # noqa: E402
from .studies import reproduce as reproduce  # noqa: E402
from .studies import sweep_gaits as sweep_gaits  # noqa: E402

__all__ = [
    "BipedParams",
    "CodesignOptions",
    "CodesignResult",
    "DesignBounds",
    "DesignMetrics",
    "GaitSolution",
    "GaitSpec",
    "GaitSweep",
    "MultiStartResult",
    "Objective",
    "PFL",
    "PoincareResult",
    "Reference",
    "ReproConfig",
    "SimOptions",
    "SolverOptions",
    "Stability",
    "StableGait",
    "StepResult",
    "TVLQR",
    "Trajectory",
    "clear_caches",
    "closed_loop_metrics",
    "codesign",
    "control",
    "default_guess",
    "design_metrics",
    "distributed",
    "enable_compilation_cache",
    "fixed_point",
    "from_masses",
    "gait",
    "lambda_and_gradient",
    "local_pool",
    "minimize",
    "model",
    "multistart",
    "nlp",
    "optimal_cot",
    "optimal_cot_gradient",
    "optimize",
    "optimize_stable",
    "paper_params",
    "pareto_front",
    "reproduce",
    "run_tasks",
    "simulate",
    "simulate_step",
    "stability",
    "sweep_gaits",
    "walk",
]

try:
    __version__ = _metadata.version("jaxbiped")
except _metadata.PackageNotFoundError:  # a source tree on the path, not installed
    __version__ = "0+unknown"
