"""Co-design: derivatives of gait and closed-loop metrics with respect to the
masses and the PFL gain, and a gradient-based outer optimizer.

- `optimal_cot`, `optimal_cot_gradient`: COT*(masses) and dCOT*/dm (implicit layer; envelope theorem);
- `closed_loop_metrics`: lambda and the simulated COT at the Poincare fixed point, differentiable;
- `lambda_and_gradient`: lambda and the simulated COT with their gradients in every knot
  value of the gait (q, dq, u) and in wn, by reverse mode; `gait_lambda` the values alone;
- `design_metrics`: both for a design (femur kg, tibia kg, wn) with gradients, gait sensitivity included;
- `codesign`, `pareto_front`: the outer optimization and the weight sweep;
- `optimize_stable` (`Stability`, `StableGait`): the gait minimising COT subject to
  lambda <= lambda_max, by sequential linearisation of lambda.
"""

from .closed_loop import ClosedLoopMetrics as ClosedLoopMetrics
from .closed_loop import closed_loop_metrics as closed_loop_metrics
from .closed_loop import dominant_eigen as dominant_eigen
from .design import DesignBounds as DesignBounds
from .design import DesignMetrics as DesignMetrics
from .design import GaitState as GaitState
from .design import design_metrics as design_metrics
from .gait_gradient import GaitGradient as GaitGradient
from .gait_gradient import gait_lambda as gait_lambda
from .gait_gradient import lambda_and_gradient as lambda_and_gradient
from .gradients import optimal_cot as optimal_cot
from .gradients import optimal_cot_gradient as optimal_cot_gradient
from .outer import CodesignOptions as CodesignOptions
from .outer import CodesignResult as CodesignResult
from .outer import Objective as Objective
from .outer import codesign as codesign
from .pareto import best_gain as best_gain
from .pareto import dominance as dominance
from .pareto import paper_designs as paper_designs
from .pareto import pareto_front as pareto_front
from .pareto import plot_pareto as plot_pareto
from .stable_gait import Stability as Stability
from .stable_gait import StableGait as StableGait
from .stable_gait import optimize_stable as optimize_stable
from .stable_gait import orbit_lambda as orbit_lambda
