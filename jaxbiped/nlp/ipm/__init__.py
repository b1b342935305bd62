"""Primal-dual interior-point method (IPOPT-style) as one ``lax.while_loop``.

Written from A. Waechter, L. T. Biegler, "On the implementation of an
interior-point filter line-search algorithm for large-scale nonlinear
programming", Math. Program. 106 (2006).  Each iteration: exact Hessian of
the Lagrangian, inertia-corrected Newton step on the barrier problem,
fraction to the boundary, filter line search with second-order
corrections, monotone barrier update; a restoration phase when the line
search fails.  The parts, one module each:

* `problem` -- the slack formulation, bounds, evaluation, violation;
* `state` -- the loop's state (`IterateState`);
* `initialisation` -- start point, scaling, warm start, multiplier
  estimate;
* `iterate` -- derivatives and optimality measures at an iterate;
* `termination` -- the scaled optimality error and stopping tests;
* `barrier` -- the monotone barrier update;
* `direction` -- the Newton system and inertia correction;
* `filter` -- the filter and the acceptance test;
* `line_search` -- fraction to the boundary, backtracking, SOC;
* `restoration` -- the restoration phase;
* `step` -- one iteration's step and the primal-dual update;
* `output` -- iteration table and the result;
* `loop` -- `solve`, the outer loop.

Each module's docstring says where it departs from IPOPT.  All parts trace
into one program: moving code between them does not change it.
"""

from .loop import solve as solve
