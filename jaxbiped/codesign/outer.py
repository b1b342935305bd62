"""`codesign`: gradient-based outer optimization of (femur mass, tibia mass, wn).

Projected gradient descent in box-scaled variables with a backtracking
(Armijo) line search: a trial design is accepted only if the objective
decreases by at least 1e-4 times the predicted decrease, so the accepted
path is monotone by construction. Every trial re-solves the gait from the
current optimum (continuation: one warm stage) and the fixed point from the
current fixed point, so the path follows one gait branch and one orbit. A
trial whose gait re-solve or fixed point fails is rejected like an uphill
one (the step shrinks).
"""

from __future__ import annotations

import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from ..gait.optimize import optimize
from ..gait.spec import GaitSpec
from ..model import from_masses
from .design import DESIGN_NAMES, DesignBounds, DesignMetrics, GaitState, design_metrics


class Objective(eqx.Module):
    """Outer objective of `DesignMetrics`.

    - weighted (`lambda_max` None): ``weight * cot_sim + (1 - weight) * lam``,
      `weight` in [0, 1];
    - constrained (`lambda_max` set): ``cot_sim + penalty * max(0, lam - lambda_max)^2``
      (quadratic penalty; `weight` ignored).
    """

    weight: float = eqx.field(default=0.5, static=True)
    lambda_max: float | None = eqx.field(default=None, static=True)
    penalty: float = eqx.field(default=10.0, static=True)

    def __check_init__(self):
        if not 0.0 <= float(self.weight) <= 1.0:
            raise ValueError(f"Objective.weight must be in [0, 1], got {self.weight}")
        if self.lambda_max is not None and not float(self.lambda_max) > 0:
            raise ValueError(f"Objective.lambda_max must be > 0, got {self.lambda_max}")
        if not float(self.penalty) > 0:
            raise ValueError(f"Objective.penalty must be > 0, got {self.penalty}")

    def value_and_grad(self, m: DesignMetrics):
        """(value, gradient (3,)) of the objective at the metrics `m`."""
        if self.lambda_max is None:
            w = float(self.weight)
            return (
                w * float(m.cot_sim) + (1 - w) * float(m.lam),
                w * np.asarray(m.grad_cot_sim) + (1 - w) * np.asarray(m.grad_lam),
            )
        excess = max(0.0, float(m.lam) - float(self.lambda_max))
        return (
            float(m.cot_sim) + self.penalty * excess**2,
            np.asarray(m.grad_cot_sim) + 2 * self.penalty * excess * np.asarray(m.grad_lam),
        )

    def describe(self) -> str:
        if self.lambda_max is None:
            return f"{self.weight:g} * COT_sim + {1 - self.weight:g} * lambda"
        return f"COT_sim + {self.penalty:g} * max(0, lambda - {self.lambda_max:g})^2"


class CodesignOptions(eqx.Module):
    """Outer-loop settings. `iterations`: accepted-or-failed outer iterations;
    `step`: first trial step as a fraction of the box width (scaled variables);
    `shrink` / `grow`: step factors after a rejection / an acceptance;
    `max_backtracks` per iteration; stop when the scaled projected step is
    below `xtol` or the objective decrease below `ftol` (relative);
    `warmup_steps`: walk before the first fixed-point solve."""

    iterations: int = eqx.field(default=20, static=True)
    step: float = eqx.field(default=0.03, static=True)
    shrink: float = eqx.field(default=0.5, static=True)
    grow: float = eqx.field(default=1.5, static=True)
    max_step: float = eqx.field(default=0.1, static=True)
    max_backtracks: int = eqx.field(default=5, static=True)
    xtol: float = eqx.field(default=1e-4, static=True)
    ftol: float = eqx.field(default=1e-7, static=True)
    warmup_steps: int = eqx.field(default=0, static=True)

    def __check_init__(self):
        if self.iterations < 0:
            raise ValueError(f"CodesignOptions.iterations must be >= 0, got {self.iterations}")
        if not 0 < self.step <= self.max_step:
            raise ValueError(f"CodesignOptions.step must be in (0, max_step], got {self.step}")
        if not 0 < self.shrink < 1:
            raise ValueError(f"CodesignOptions.shrink must be in (0, 1), got {self.shrink}")


class CodesignResult(eqx.Module):
    """Path of accepted outer iterates (index 0 = the start).

    Attributes:
        designs: (K, 3) femur kg, tibia kg, wn rad/s.
        masses: (K, 5) kg.
        objective, cot_sim, lam, cot_opt: (K,) each.
        gap: (K,) dominant-eigenvalue gap.
        grad: (K, 3) objective gradient.
        trials: evaluations, rejected ones included.
        status: `"converged"`, `"max_iterations"`, `"line_search_failed"` or
            `"start_failed"`.
        final: `DesignMetrics` of the last accepted design.
        objective_name: the objective's name.
        seconds: wall time.
    """

    designs: np.ndarray
    masses: np.ndarray
    objective: np.ndarray
    cot_sim: np.ndarray
    lam: np.ndarray
    cot_opt: np.ndarray
    gap: np.ndarray
    grad: np.ndarray
    trials: int
    status: str
    final: DesignMetrics
    objective_name: str
    seconds: float

    @property
    def design(self) -> np.ndarray:
        return self.designs[-1]

    def rows(self) -> list:
        """The path as JSON-ready dicts."""
        out = []
        for i in range(len(self.objective)):
            out.append(
                {
                    "iteration": i,
                    **{n: float(v) for n, v in zip(DESIGN_NAMES, self.designs[i], strict=True)},
                    "torso_mass": float(self.masses[i, 4]),
                    "objective": float(self.objective[i]),
                    "cot_sim": float(self.cot_sim[i]),
                    "lambda": float(self.lam[i]),
                    "cot_opt": float(self.cot_opt[i]),
                    "gap": float(self.gap[i]),
                }
            )
        return out


def _fmt(i, n, f, m: DesignMetrics, note, t):
    d = np.asarray(m.design)
    return (
        f"[{i:3d}/{n}] f={f:.6f}  COT_sim={float(m.cot_sim):.5f}  lambda={float(m.lam):.5f}  "
        f"COT*={float(m.cot_opt):.5f}  femur={d[0]:.3f} tibia={d[1]:.3f} wn={d[2]:.2f}  "
        f"{note}  ({t:.0f} s)"
    )


def _evaluate(design, warm, x_guess, bounds, warmup_steps, sim_options):
    try:
        m = jax.block_until_ready(
            design_metrics(
                design,
                warm,
                x_guess=x_guess,
                bounds=bounds,
                warmup_steps=warmup_steps,
                sim_options=sim_options,
            )
        )
    except jax.errors.JaxRuntimeError:  # a runtime check inside the solvers fired
        return None, False
    ok = m.converged and np.isfinite(float(m.lam)) and np.isfinite(float(m.cot_sim))
    return m, ok


def codesign(
    objective: Objective,
    init,
    bounds: DesignBounds = DesignBounds(),
    *,
    warm=None,
    spec: GaitSpec | None = None,
    x_guess=None,
    options: CodesignOptions = CodesignOptions(),
    sim_options=None,
    verbose: bool = True,
    print_fn=print,
) -> CodesignResult:
    """Minimise `objective` over designs (femur kg, tibia kg, wn rad/s) from `init` (3,).

    `warm`: a converged `GaitSolution`/`GaitState` near `init`'s masses (default:
    `optimize` at `init`'s masses with `spec`, default ``GaitSpec()``); `x_guess`:
    start of the first fixed-point solve (default the nominal gait state).
    Prints one line per outer iteration when `verbose`. See module docstring.
    """
    from ..simulate import SimOptions

    if not isinstance(objective, Objective):
        raise ValueError(f"objective must be an Objective, got {type(objective).__name__}")
    sim_options = SimOptions() if sim_options is None else sim_options
    d = bounds.check(init)
    t0 = time.perf_counter()
    if warm is None:
        spec = GaitSpec() if spec is None else spec
        warm = optimize(from_masses(bounds.masses(jnp.asarray(d))), spec)
        if not warm.converged:
            raise ValueError(f"the gait at init does not converge: {warm.message()}")
    state = warm if isinstance(warm, GaitState) else GaitState.from_solution(warm)
    log = print_fn if verbose else (lambda *a, **k: None)
    n = options.iterations

    m, ok = _evaluate(d, state, x_guess, bounds, options.warmup_steps, sim_options)
    trials = 1
    path = []

    def record(m):
        f, g = objective.value_and_grad(m)
        path.append(
            (
                np.asarray(m.design),
                np.asarray(m.masses),
                f,
                float(m.cot_sim),
                float(m.lam),
                float(m.cot_opt),
                float(m.closed_loop.gap),
                g,
            )
        )
        return f, g

    if m is None:
        raise ValueError(f"the metrics at init {list(d)} failed with a runtime error")
    if not ok:
        f, g = record(m)
        log(_fmt(0, n, f, m, "start FAILED (gait or fixed point)", time.perf_counter() - t0))
        return _result(path, trials, "start_failed", m, objective, t0)
    f, g = record(m)
    log(_fmt(0, n, f, m, "start", time.perf_counter() - t0))
    scale = bounds.scale()
    alpha, status = options.step, "max_iterations"
    for it in range(1, n + 1):
        gs = g * scale  # gradient in scaled variables y = d / scale
        gnorm = np.linalg.norm(gs)
        if gnorm == 0 or not np.isfinite(gnorm):
            status = "converged" if gnorm == 0 else "line_search_failed"
            break
        accepted = False
        for _ in range(options.max_backtracks + 1):
            trial = bounds.project(d - alpha * scale * gs / gnorm)
            dy = (trial - d) / scale
            if np.linalg.norm(dy) < options.xtol:
                break
            mt, ok = _evaluate(trial, m.gait, m.closed_loop.fixed_point, bounds, 0, sim_options)
            trials += 1
            if ok:
                ft, _ = objective.value_and_grad(mt)
                if ft <= f + 1e-4 * float(g @ (trial - d)):
                    accepted = True
                    break
            alpha *= options.shrink
        if not accepted:
            status = "converged" if np.linalg.norm(dy) < options.xtol else "line_search_failed"
            log(f"[{it:3d}/{n}] no acceptable step ({status}), step {alpha:.2e}")
            break
        f_old, d, m = f, trial, mt
        f, g = record(m)
        log(_fmt(it, n, f, m, f"step {alpha:.3f}", time.perf_counter() - t0))
        alpha = min(alpha * options.grow, options.max_step)
        if f_old - f <= options.ftol * max(1.0, abs(f_old)):
            status = "converged"
            break
    return _result(path, trials, status, m, objective, t0)


def _result(path, trials, status, m, objective, t0):
    cols = list(zip(*path, strict=True))
    return CodesignResult(
        designs=np.stack(cols[0]),
        masses=np.stack(cols[1]),
        objective=np.array(cols[2]),
        cot_sim=np.array(cols[3]),
        lam=np.array(cols[4]),
        cot_opt=np.array(cols[5]),
        gap=np.array(cols[6]),
        grad=np.stack(cols[7]),
        trials=trials,
        status=status,
        final=m,
        objective_name=objective.describe(),
        seconds=time.perf_counter() - t0,
    )
