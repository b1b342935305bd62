"""The measurements behind the paper's qualitative observations, on synthetic
gaits whose answer is known by construction (each check must flip)."""

import types
from pathlib import Path

import numpy as np
import pytest

from jaxbiped import model
from jaxbiped.gait import GaitSpec
from jaxbiped.io import load_gait
from jaxbiped.studies import gait_features as gf

DATA_DIR = Path(__file__).parent / "data"


def _fake(u=None, dq=None, q=None, n=60):
    spec = GaitSpec(knots=n)
    t = np.linspace(0.0, 0.6, n + 1)
    q = np.tile([np.pi, np.pi, 0.0, 0.0, 0.0], (n + 1, 1)) if q is None else q
    dq = np.full((n + 1, 5), 0.5) if dq is None else dq
    u = np.zeros((n, 4)) if u is None else u
    return types.SimpleNamespace(
        params=model.paper_params(5), spec=spec, t=t, q=q, dq=dq, u=u, converged=True
    )


def test_stance_hip_torque_window():
    u = np.zeros((60, 4))
    u[5, 0] = -100.0
    assert gf.stance_hip_torque_peak(_fake(u=u)).found
    u[5, 0] = -300.0
    assert not gf.stance_hip_torque_peak(_fake(u=u)).found
    u[5, 0], u[40, 0] = -10.0, -100.0  # the peak must come early in the step
    assert not gf.stance_hip_torque_peak(_fake(u=u)).found


def test_toe_off_needs_a_late_rise():
    dq = np.full((61, 5), 0.5)
    assert not gf.late_toe_off(_fake(dq=dq)).found
    dq[-3:, 2] = 3.0
    f = gf.late_toe_off(_fake(dq=dq))
    assert f.found and f.values["dq3"] == pytest.approx(6.0)


def test_roughness_and_oscillation_count():
    u = np.zeros((60, 4))
    u[:, 1] = np.where(np.arange(60) % 2 == 0, 1.0, -1.0)  # zig-zag: every increment flips
    s = _fake(u=u)
    assert gf.oscillation(s) == 58
    assert gf.roughness(s) == pytest.approx(2.0 * 59)
    u[:, 1] = np.linspace(0.0, 1.0, 60)  # monotone: no flips
    assert gf.oscillation(_fake(u=u)) == 0


def test_comparisons_need_converged_partners():
    s = _fake()
    assert gf.u2_smoother(s, None).found is None
    failed = _fake()
    failed.converged = False
    assert gf.foh_oscillatory(s, failed).found is None


def test_features_on_a_real_optimum():
    """IPOPT's set-5 optimum (tests/data), which meets the 2 cm clearance at
    every knot but the exempt ones: the measured smallest gap is >= 0 (to the
    solver's tolerance), and raising the clearance by 1 mm lowers it by
    exactly 1 mm and ends the grazing. The COM measure is the ratio of its
    two ranges, both positive, and flips with its threshold."""
    t, traj, _ = load_gait(DATA_DIR / "set5_gait.npz")
    s = _fake(q=np.asarray(traj.q), dq=np.asarray(traj.dq), u=np.asarray(traj.u))
    s.t = t
    g = gf.swing_foot_grazes(s)
    gap = g.values["min_gap_mid_m"]
    assert gap >= -1e-6, g
    assert g.found == (gap <= 1e-6) and g.found == bool(g.values["active_knots"])
    s.spec = GaitSpec(knots=60, clearance=s.spec.clearance + 1e-3)
    higher = gf.swing_foot_grazes(s)
    assert higher.values["min_gap_mid_m"] == pytest.approx(gap - 1e-3, abs=1e-12)
    assert not higher.found
    c = gf.com_flattens(s)
    v = c.values
    assert v["com_range_m"] > 0 and v["arc_range_m"] > 0
    assert v["ratio"] == pytest.approx(v["com_range_m"] / v["arc_range_m"], rel=1e-12)
    assert gf.com_flattens(s, ratio_max=v["ratio"] * 1.01).found
    assert not gf.com_flattens(s, ratio_max=v["ratio"] * 0.99).found
    md = gf.markdown([g, c])
    assert md.count("\n") == 3
