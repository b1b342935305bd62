"""Gait optimization end to end, on a coarse grid (N = 20) to keep the suite fast."""

import importlib
import json
from pathlib import Path

import numpy as np
import pytest

from jaxbiped import cli, model
from jaxbiped.cache import ProgramCache
from jaxbiped.gait import GaitSpec, optimize
from jaxbiped.gait.optimize import NO_CONTINUATION

pytestmark = pytest.mark.slow

SPEC20 = GaitSpec(knots=20, exempt=2)


def test_set5_converges_and_meets_every_constraint(set5_n20):
    sol = set5_n20
    assert sol.converged, sol.message()
    assert sol.status == "converged"
    # every constraint of docs/formulation.md, the redundant ones included
    assert sol.report.max_violation < 1e-8, sol.report.describe()
    assert sol.report.min_clearance > -1e-8
    assert sol.report.min_normal_force > -1e-6
    assert sol.report.periodicity_error < 1e-8
    assert sol.report.normal_impulse >= -1e-8
    # the regularised COT is the optimized value and bounds the exact one
    assert 0 < sol.cot_unregularised <= sol.cot
    assert sol.iterations == sum(s.iterations for s in sol.stages)
    assert [s.cost for s in sol.stages][0] == "u2"


def test_warm_start_from_the_optimum_is_cheap(set5_n20):
    """Re-solving a slightly heavier torso from the set-5 optimum (primal + dual)."""
    masses = np.array(model.PAPER_MASS_SETS[5]) + np.array([0, 0, 0, 0, 0.5])
    warm = optimize(model.from_masses(masses), SPEC20, init=set5_n20)
    assert warm.converged, warm.message()
    assert warm.iterations < 0.25 * set5_n20.iterations
    # +0.5 kg of torso moves the optimum a little: the default warm re-solve
    # (barrier 1e-8, push 1e-8) must stay on the base optimum's branch, not
    # wander to another local optimum. Which start wanders is a matter of
    # round-off: with one build of this code a barrier-1e-4 warm start moved
    # the joint angles by 0.29 rad and COT by 7 %; with the current one it
    # lands where this does. Starting from the default guess instead of the
    # optimum's trajectory fails this check (0.96 rad).
    dq = np.max(np.abs(np.asarray(warm.trajectory.q) - np.asarray(set5_n20.trajectory.q)))
    assert dq < 0.02, dq
    assert warm.cot == pytest.approx(set5_n20.cot, rel=0.01)


def test_torque_scale_changes_the_coordinates_not_the_problem(set5_n20):
    """A solve in scaled torques meets every constraint, and its optimum,
    with its constraint multipliers, is already an optimum of the unscaled
    solver: a warm start there converges at once, where it is. (The torques
    have no bounds here, so their bound multipliers are zero either way; the
    scaling of bound multipliers is checked on HS071 in test_nlp_features.)"""
    import dataclasses

    scaled_spec = dataclasses.replace(SPEC20, torque_scale=3.0)
    scaled = optimize(model.paper_params(5), scaled_spec)
    assert scaled.converged, scaled.message()
    assert scaled.report.max_violation < 1e-8, scaled.report.describe()
    assert scaled.spec.options_summary()["torque_scale"] == 3.0
    check = optimize(model.paper_params(5), SPEC20, init=scaled)  # unscaled, warm
    assert check.converged, check.message()
    assert check.iterations <= 3, check.iterations
    assert check.cot == pytest.approx(scaled.cot, rel=1e-7)
    du = np.max(np.abs(np.asarray(check.trajectory.u) - np.asarray(scaled.trajectory.u)))
    assert du < 1e-3, du  # N m
    with pytest.raises(ValueError, match="torque_scale"):
        GaitSpec(torque_scale=0.0)


def test_progress_lines(set5_n20, monkeypatch):
    """`progress` announces each one-off preparation before it starts (the
    first-use silence it replaces was tens of seconds) and reports every stage."""
    om = importlib.import_module("jaxbiped.gait.optimize")  # the module, not the function

    # a process that has neither the structure nor the program yet (both come
    # from the test suite's on-disk caches here, so this stays cheap)
    monkeypatch.setattr(om, "_STRUCTURES", {})
    monkeypatch.setattr(om, "_COMPILED", ProgramCache(maxsize=8))
    lines = []
    masses = np.array(model.PAPER_MASS_SETS[5]) + np.array([0, 0, 0, 0, 0.5])
    warm = optimize(model.from_masses(masses), SPEC20, init=set5_n20, progress=lines.append)
    assert warm.converged, warm.message()
    assert lines[0].startswith("finding the sparsity pattern")
    assert lines[1].startswith("sparsity pattern ready in")
    assert lines[2].startswith("compiling the stage solve, N=20")
    assert lines[3] == f"compiled in {warm.compile_seconds:.1f} s"
    (stage,) = warm.stages
    assert lines[4].startswith(
        f"stage 1/1 (cot, eps2=0.01): converged, {stage.iterations} "
        f"iterations, objective {stage.objective:.6g}, "
    )
    assert len(lines) == 5
    # once prepared, only the stages are reported
    lines.clear()
    optimize(model.from_masses(masses), SPEC20, init=warm, progress=lines.append)
    assert len(lines) == 1 and lines[0].startswith("stage 1/1 ")
    with pytest.raises(ValueError, match="progress"):
        optimize(model.from_masses(masses), SPEC20, init=warm, progress="yes")


def test_impossible_stride_is_reported_infeasible():
    sol = optimize(model.paper_params(5), GaitSpec(knots=20, exempt=2, stride=3.0))
    assert not sol.converged
    assert sol.status in ("infeasible", "restoration_failed", "max_iterations"), sol.status
    assert (
        "swing foot" in sol.message() or "periodicity" in sol.message() or "defect" in sol.message()
    )


def test_cli_json(tmp_path, capsys):
    rc = cli.main(["optimize", "--set", "5", "--knots", "20", "--json", "--out", str(tmp_path)])
    captured = capsys.readouterr()
    out = json.loads(captured.out)  # progress goes to stderr, stdout stays one object
    assert "stage 1/6 (u2" in captured.err
    assert rc == 0
    for key in (
        "status",
        "converged",
        "iterations",
        "cot",
        "cot_unregularised",
        "max_violation",
        "solve_seconds",
        "compile_seconds",
    ):
        assert key in out
    assert out["converged"] is True
    saved = np.load(tmp_path / "gait.npz")
    assert saved["q"].shape == (21, 5) and saved["u"].shape == (20, 4)
    meta = json.loads((tmp_path / "gait.json").read_text())
    assert meta["solver"]["status"] == "converged"
    for fig in (
        "fig2_stick_figure.png",
        "fig3_joint_angles.png",
        "fig4_joint_velocities.png",
        "fig5_torques.png",
        "gait.gif",
    ):
        assert (tmp_path / fig).stat().st_size > 1000


def test_cli_continuation_names_the_schedule(capsys):
    from jaxbiped.gait import CONTINUATIONS

    assert set(cli.CONTINUATION_NAMES) == set(CONTINUATIONS)
    rc = cli.main(["optimize", "--knots", "20", "--continuation", "soft", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["converged"] is True and out["continuation"] == "soft"
    # the u^2 stage at the spec's eps^2, then the soft COT ladder down to it
    assert [s["eps2"] for s in out["stages"]] == [0.01, 10.0, 3.0, 1.0, 0.3, 0.1, 0.03, 0.01]
    assert [s["cost"] for s in out["stages"]] == ["u2"] + ["cot"] * 7
    with pytest.raises(SystemExit) as exc:
        cli.main(["optimize", "--continuation", "steep"])
    assert exc.value.code == 2
    assert "steep" in capsys.readouterr().err


def test_cli_saves_elsewhere_when_out_fails_after_the_solve(tmp_path, monkeypatch, capsys):
    """A disk that fills during the writes does not lose the solve: the results
    go to a new temporary folder, named on stderr and in the JSON, exit code 3."""
    import errno
    import tempfile

    import jaxbiped.io as jio

    out, tmp = tmp_path / "out", tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    real = jio.atomic_savez

    def full_disk(path, **arrays):
        if Path(path).is_relative_to(out):
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(path, **arrays)

    monkeypatch.setattr(jio, "atomic_savez", full_disk)
    argv = ["optimize", "--knots", "20", "--no-figures", "--json", "--out", str(out)]
    assert cli.main(argv) == cli.EXIT_RESCUED
    captured = capsys.readouterr()
    summary = json.loads(captured.out)
    (rescue,) = tmp.iterdir()
    assert str(rescue) in captured.err and "No space left" in captured.err
    assert summary["write_error"] in captured.err
    assert Path(summary["files"]["trajectory"]).parent == rescue
    with np.load(rescue / "gait.npz") as g:
        assert g["q"].shape == (21, 5) and np.all(np.isfinite(g["q"]))
        assert float(g["cot"]) == summary["cot"]
    assert not (out / "gait.npz").exists()


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["optimize", "--set", "9"], "mass_set"),
        (["optimize", "--knots", "5"], "knots"),
        (["optimize", "--duration", "-1"], "duration"),
        (["optimize", "--torque-scale", "-1"], "torque_scale"),
    ],
)
def test_cli_bad_input(argv, needle, capsys):
    assert cli.main(argv) == 2
    assert needle in capsys.readouterr().err


def test_cli_bad_init_file(tmp_path, capsys):
    bad = tmp_path / "bad.npz"
    np.savez(bad, t=np.zeros(3), q=np.zeros((3, 5)), dq=np.zeros((3, 5)), u=np.zeros((2, 4)))
    assert cli.main(["optimize", "--init", str(bad)]) == 2
    assert "must have shape" in capsys.readouterr().err
    assert cli.main(["optimize", "--init", str(tmp_path / "missing.npz")]) == 2
    assert "not found" in capsys.readouterr().err


def test_continuation_attempts_pair_each_barrier_with_its_push():
    from jaxbiped.gait.optimize import WARM_RESOLVE, Continuation
    from jaxbiped.nlp import SolverOptions

    opts = SolverOptions(warm_start_bound_push=1e-6)
    # the re-solve default: a first try one barrier step above the final one, then
    # the ordinary warm settings
    assert WARM_RESOLVE.attempts(opts) == [(1e-8, 1e-8), (1e-4, 1e-6), (1e-2, 1e-6)]
    assert Continuation().attempts(opts) == [(1e-4, 1e-6), (1e-2, 1e-6)]
    assert NO_CONTINUATION.attempts(opts) == [(1e-4, 1e-6)]
