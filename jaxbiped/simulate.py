"""Hybrid closed-loop simulation: diffrax single support, touchdown events, impacts.

One step is integrated interval by interval over the reference's knot grid
(``lax.scan`` of ``diffeqsolve``), so the zero-order-hold feed-forward u_k is
applied on [t_k, t_{k+1}] including its right end: the solver is told the
interval instead of looking it up from t (docs/formulation.md section 3). If no
touchdown happened by T, the step continues on [T, max_duration_factor * T]
with the reference held (`Reference.hold`).

Events (diffrax `Event` with an optimistix Newton root finder):

- touchdown: swing-foot height crosses zero, armed after `arm_fraction` of
  the knots (the swing foot starts on the ground);
- fall: a non-foot point (knees, hip, head) reaches the ground or the hip drops
  below `min_hip_height`. No touchdown by the end is also a fall.

The state is x = [q, dq] (10,); an 11th component integrates the actuator
work sum_n |u_n dq_n| (J). Everything is pure JAX: `simulate_step` and `walk`
jit, vmap (over gains, parameters, states) and differentiate.
"""

from __future__ import annotations

import diffrax
import equinox as eqx
import jax
import jax.numpy as jnp
import optimistix as optx

from . import model
from .model import BipedParams

PUSH_POINTS = ("hip", "knee", "torso")
ADJOINTS = ("forward", "reverse", "direct")
_ADJOINT = {
    "forward": diffrax.ForwardMode,
    "reverse": diffrax.RecursiveCheckpointAdjoint,
    "direct": diffrax.DirectAdjoint,
}


class SimOptions(eqx.Module):
    """Integrator settings. Tolerances default to 1e-9 (the paper's).

    `adjoint`: ``"forward"`` (default; `jax.jvp`/`jax.jacfwd` through the step, which is
    what Poincare Jacobians and few-parameter gradients need), ``"reverse"``
    (`jax.grad`, recursive checkpointing; no forward mode) or ``"direct"``
    (diffrax `DirectAdjoint`: both modes, so reverse over forward for mixed second
    derivatives; slower, and its cost grows with `max_steps`).
    """

    rtol: float = eqx.field(default=1e-9, static=True)
    atol: float = eqx.field(default=1e-9, static=True)
    max_duration_factor: float = eqx.field(default=2.0, static=True)
    arm_fraction: float = eqx.field(default=0.25, static=True)
    min_hip_height: float = eqx.field(default=0.4, static=True)
    max_steps: int = eqx.field(default=4096, static=True)
    adjoint: str = eqx.field(default="forward", static=True)

    def __check_init__(self):
        if self.adjoint not in ADJOINTS:
            raise ValueError(f"SimOptions.adjoint must be one of {ADJOINTS}, got {self.adjoint!r}")
        if not (self.rtol > 0 and self.atol > 0):
            raise ValueError(
                f"SimOptions.rtol and atol must be positive, got {self.rtol}, {self.atol}"
            )


class Push(eqx.Module):
    """An impulse `impulse` (2,) N s (F dt, world frame) at `point` (hip, knee = stance
    knee, torso COM), applied at `time` s after the start of the step (0 <= time < T;
    any other time, e.g. -1, means no push).

    `point` is a name from `PUSH_POINTS` or its index there. It is stored as the
    index, an array: pushes at different points then share one compiled walk and
    batch under `vmap`.
    """

    impulse: jax.Array
    time: jax.Array
    point: jax.Array

    def __init__(self, impulse, time, point="hip"):
        if isinstance(point, str):
            if point not in PUSH_POINTS:
                raise ValueError(f"Push.point must be one of {PUSH_POINTS}, got {point!r}")
            point = PUSH_POINTS.index(point)
        self.impulse = jnp.asarray(impulse, dtype=float)
        self.time = jnp.asarray(time, dtype=float)
        self.point = jnp.asarray(point, dtype=int)


def make_push(point="hip", magnitude=10.0, direction=(1.0, 0.0), time=0.1) -> Push:
    """A push of `magnitude` N s along `direction` (normalised) at `point` (a name from
    `PUSH_POINTS` or its index), `time` s into the step."""
    d = jnp.asarray(direction, dtype=float)
    if d.shape != (2,):
        raise ValueError(f"push direction must have shape (2,), got {d.shape}")
    if not isinstance(time, jax.core.Tracer) and not float(time) >= 0.0:
        raise ValueError(f"push time must be >= 0 s, got {time}")
    return Push(impulse=magnitude * d / jnp.linalg.norm(d), time=time, point=point)


def push_velocity_change(q, push: Push, params: BipedParams):
    """dq+ - dq- = D^-1 J_p^T (F dt) for the push."""
    joints = model.kinematics.joint_coefficients(params)
    # every point's position is linear in its coefficient vector, so selecting
    # the vector selects the Jacobian: one code path for all points
    coeffs = jnp.stack(
        [joints[2], joints[1], model.kinematics.point_coefficients(params, 4, params.com[4])]
    )[push.point]
    J = model.kinematics.jacobian(q, coeffs)
    return jnp.linalg.solve(model.mass_matrix(q, params), J.T @ push.impulse)


class StepResult(eqx.Module):
    """One simulated step (batched along a leading axis by `walk`).

    Attributes:
        x_start: (10,) state after the previous impact.
        x_minus: (10,) just before touchdown.
        x_plus: (10,) after impact and relabelling.
        duration: s.
        step_length: m, swing-foot x at touchdown.
        work: J, integral of sum |u dq|.
        cot: work / (M g step_length).
        impulse: (2,) N s.
        touchdown, fell: bool.
        ts, xs: (2N,) and (2N, 10) samples at the knot grid (NaN after the step ended).
        energy: (2N,) mechanical energy (J) at the samples.
        work_samples: (2N,) actuator work done since the step began (J) at the samples.
    """

    x_start: jax.Array
    x_minus: jax.Array
    x_plus: jax.Array
    duration: jax.Array
    step_length: jax.Array
    work: jax.Array
    cot: jax.Array
    impulse: jax.Array
    touchdown: jax.Array
    fell: jax.Array
    ts: jax.Array
    xs: jax.Array
    energy: jax.Array
    work_samples: jax.Array


def vector_field(t, y, args):
    """Closed-loop single-support vector field of the simulator's state.

    `y` (11,): q (5,) rad, dq (5,) rad/s and the work so far (J); `args` =
    (controller, params, k) with k the knot interval. Returns dy/dt (11,):
    dq, ddq and the absolute power sum |u * dq| (W) of the four joints.
    """
    controller, params, k = args
    q, dq = y[:5], y[5:10]
    u = controller(t, k, q, dq, params)
    ddq = model.forward_dynamics(q, dq, u, params)
    power = jnp.sum(jnp.abs(u * dq[:4]))
    return jnp.concatenate([dq, ddq, power[None]])


def _touchdown_cond(t, y, args, **kwargs):
    controller, params, k = args
    return model.swing_foot_position(y[:5], params)[1]


def _fall_cond(t, y, args, min_hip_height):
    controller, params, k = args
    pts = model.joint_positions(y[:5], params)
    # stance knee, hip (minus the minimum height), swing knee, head
    return jnp.min(jnp.stack([pts[1, 1], pts[2, 1] - min_hip_height, pts[3, 1], pts[5, 1]]))


def _state_norm(y):
    # The work integrand sum |u dq| has kinks where a joint power changes sign;
    # under error control they would force tiny steps. Control the error of
    # the state only; the work rides along at the state's step sizes.
    return jnp.sqrt(jnp.mean(y[:10] ** 2))


def solve_segment(controller, params, y0, t0, t1, k, armed, opts: SimOptions, save_ts=None):
    """Integrate `vector_field` from `y0` (11,) over [t0, t1] s in knot interval `k`.

    Stops at touchdown when `armed` (a traced bool) or at a fall. Returns
    `(sol, hit_touchdown, hit_fall)`: the diffrax solution (its first sub-save
    holds the end state, its second the samples at `save_ts` when given) and
    the two event flags.
    """
    term = diffrax.ODETerm(vector_field)

    def td(t, y, args):
        return jnp.where(armed, _touchdown_cond(t, y, args), 1.0)

    def fall(t, y, args):
        return _fall_cond(t, y, args, opts.min_hip_height)

    # One condition, the minimum of both: with several conditions, diffrax's
    # implicit derivative of the event time meets the constant (zero) value of
    # the untriggered one and its linear solve fails under forward-mode AD.
    def cond(t, y, args, **kw):
        return jnp.minimum(td(t, y, args), fall(t, y, args))

    event = diffrax.Event(
        cond_fn=cond, root_finder=optx.Newton(rtol=opts.rtol * 1e-3, atol=opts.atol * 1e-3)
    )
    # the end state and the samples in separate sub-saves: after an event the
    # unreached sample slots are inf-filled, and must not hide the end state
    subs = [diffrax.SubSaveAt(t1=True)]
    if save_ts is not None:
        subs.append(diffrax.SubSaveAt(ts=save_ts))
    saveat = diffrax.SaveAt(subs=subs)
    sol = diffrax.diffeqsolve(
        term,
        diffrax.Dopri8(),
        t0,
        t1,
        None,
        y0,
        args=(controller, params, k),
        stepsize_controller=diffrax.PIDController(rtol=opts.rtol, atol=opts.atol, norm=_state_norm),
        event=event,
        saveat=saveat,
        max_steps=opts.max_steps,
        throw=False,
        adjoint=_ADJOINT[opts.adjoint](),
    )
    y_end = sol.ys[0][-1]
    hit = sol.event_mask
    args = (controller, params, k)
    is_td = td(sol.ts[0][-1], y_end, args) <= fall(sol.ts[0][-1], y_end, args)
    return sol, hit & is_td, hit & ~is_td


def simulate_step(
    params: BipedParams,
    controller,
    x0,
    t_knots,
    *,
    push: Push | None = None,
    options: SimOptions = SimOptions(),
) -> StepResult:
    """Simulate one step from the post-impact state `x0` (10,) on the knot grid `t_knots` (N+1,)."""
    t_knots = jnp.asarray(t_knots, dtype=float)
    n = t_knots.shape[0] - 1
    arm_from = int(round(options.arm_fraction * n))
    y0 = jnp.concatenate([jnp.asarray(x0, dtype=float), jnp.zeros(1)])
    T = t_knots[-1]

    def segment(y, t0, t1, k):
        sol, hit_td, hit_fall = solve_segment(
            controller, params, y, t0, t1, k, k >= arm_from, options
        )
        ok = (sol.result == diffrax.RESULTS.successful) | (
            sol.result == diffrax.RESULTS.event_occurred
        )
        return sol.ys[0][-1], sol.ts[0][-1], hit_td, hit_fall | ~ok

    def kick(y):
        return y.at[5:10].add(push_velocity_change(y[:5], push, params))

    def interval(carry, k):
        y, t_end, done, td, fell = carry
        # Once the step has ended the interval is skipped; under vmap `cond`
        # becomes `select` and evaluates `run` anyway, so make it a zero-length
        # solve rather than an integration of the post-event state.
        t0 = t_knots[k]
        t1 = jnp.where(done, t0, t_knots[k + 1])

        def run(y):
            if push is None:
                return segment(y, t0, t1, k)
            # A push inside the interval splits it at the push time: solve to
            # tp, kick, solve on. `inner` depends on k and the push only, not
            # on the (possibly vmapped) state, so it stays a real branch and
            # the second solve runs only in the pushed interval.
            tp, eps = push.time, 1e-12 * T
            here = (t0 - eps <= tp) & (tp < t1 - eps)
            inner = here & (tp > t0 + eps)
            y = jnp.where(here & ~inner, kick(y), y)  # push at the interval's start
            tm = jnp.where(inner, tp, t1)
            first = segment(y, t0, tm, k)

            def second(first):
                ya, ta, tda, fa = first
                ended = tda | fa  # touchdown or fall before the push: no push
                yb, tb, tdb, fb = segment(jnp.where(ended, ya, kick(ya)), tm, t1, k)
                return (
                    jnp.where(ended, ya, yb),
                    jnp.where(ended, ta, tb),
                    tda | (~ended & tdb),
                    fa | (~ended & fb),
                )

            return jax.lax.cond(inner, second, lambda f: f, first)

        def skip(y):
            return y, t_end, jnp.array(False), jnp.array(False)

        y1, t1_, hit_td, hit_fall = jax.lax.cond(done, skip, run, y)
        new = (y1, t1_, done | hit_td | hit_fall, td | hit_td, fell | hit_fall)
        sample = jnp.where(done, jnp.nan, y1)
        return new, (jnp.where(done, jnp.nan, t1_), sample)

    # a step that starts fallen (or not finite: after a fall, `walk` goes on
    # from garbage) ends at once
    fallen0 = (
        _fall_cond(t_knots[0], y0, (controller, params, 0), options.min_hip_height) < 0.0
    ) | ~jnp.all(jnp.isfinite(y0))
    init = (y0, t_knots[0], fallen0, jnp.array(False), fallen0)
    (y, t_end, done, td, fell), (ts1, ys1) = jax.lax.scan(interval, init, jnp.arange(n))

    # past T: reference held, up to max_duration_factor * T
    h = T / n
    late_ts = T + h * jnp.arange(1, n + 1) * (options.max_duration_factor - 1.0)

    def late(y):
        # zero length where the step has already ended (vmap: see `interval`)
        t_late = jnp.where(done, T, options.max_duration_factor * T)
        sol, hit_td, hit_fall = solve_segment(
            controller, params, y, T, t_late, n, True, options, save_ts=jnp.where(done, T, late_ts)
        )
        ok = (sol.result == diffrax.RESULTS.successful) | (
            sol.result == diffrax.RESULTS.event_occurred
        )
        ys = jnp.where(jnp.isfinite(sol.ys[1]), sol.ys[1], jnp.nan)
        ts = jnp.where(jnp.isfinite(sol.ts[1]), sol.ts[1], jnp.nan)
        return sol.ys[0][-1], sol.ts[0][-1], hit_td, hit_fall | ~ok, ts, ys

    def none(y):
        nan = jnp.full((n,), jnp.nan)
        return y, t_end, jnp.array(False), jnp.array(False), nan, jnp.full((n, 11), jnp.nan)

    y, t_end, td2, fall2, ts2, ys2 = jax.lax.cond(done, none, late, y)
    td = td | td2
    fell = fell | fall2 | ~td

    q_minus, dq_minus = y[:5], y[5:10]
    imp = model.impact(q_minus, dq_minus, params)
    x_minus = y[:10]
    x_plus = jnp.concatenate([imp.q_plus, imp.dq_plus])
    step_length = model.swing_foot_position(q_minus, params)[0]
    work = y[10]
    ts = jnp.concatenate([ts1, ts2])
    ys = jnp.concatenate([ys1, ys2])
    xs = ys[:, :10]
    energy = jax.vmap(lambda x: model.total_energy(x[:5], x[5:], params))(jnp.nan_to_num(xs))
    energy = jnp.where(jnp.isfinite(ts), energy, jnp.nan)
    return StepResult(
        x_start=jnp.asarray(x0, dtype=float),
        x_minus=x_minus,
        x_plus=x_plus,
        duration=t_end,
        step_length=step_length,
        work=work,
        cot=work / (params.total_mass * params.g * step_length),
        impulse=imp.impulse,
        touchdown=td,
        fell=fell,
        ts=ts,
        xs=xs,
        energy=energy,
        work_samples=ys[:, 10],
    )


def walk(
    params: BipedParams,
    controller,
    x0,
    t_knots,
    steps: int,
    *,
    push: Push | None = None,
    push_step: int = 0,
    options: SimOptions = SimOptions(),
) -> StepResult:
    """Simulate `steps` steps from `x0`; fields of the result gain a leading (steps,) axis.

    After a fall the remaining steps are marked fallen (their numbers are meaningless).
    `push` acts during step `push_step`.
    """
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")

    def one(carry, i):
        x, fallen = carry

        def go(x):
            if push is None:
                return simulate_step(params, controller, x, t_knots, options=options)
            no_push = eqx.tree_at(lambda p: p.time, push, jnp.asarray(-1.0))
            this = jax.tree_util.tree_map(
                lambda a, b: jnp.where(i == push_step, a, b), push, no_push
            )
            return simulate_step(params, controller, x, t_knots, push=this, options=options)

        res = go(x)
        res = eqx.tree_at(lambda r: r.fell, res, res.fell | fallen)
        return (res.x_plus, res.fell), res

    _, results = jax.lax.scan(
        one, (jnp.asarray(x0, dtype=float), jnp.array(False)), jnp.arange(steps)
    )
    return results
