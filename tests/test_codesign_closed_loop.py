"""Closed-loop co-design metrics: dlambda/dwn, dlambda/dm, dCOT_sim against
central finite differences of re-solved fixed points and re-optimized gaits;
the outer optimizer's monotone descent; input checks.

One N = 12 gait (paper set 5, conftest's `set5_n12`) is optimized once per
test worker; every derivative and every finite difference uses the same
compiled programs.
"""

import jax.numpy as jnp
import numpy as np
import pytest

import jaxbiped as jb
from jaxbiped.codesign import (
    CodesignOptions,
    DesignBounds,
    Objective,
    codesign,
    design_metrics,
    dominant_eigen,
    pareto_front,
)
from jaxbiped.model import PAPER_MASS_SETS

pytestmark = pytest.mark.slow

SPEC = jb.GaitSpec(knots=12, exempt=1)
WN = (
    100.0  # a gain where the nominal-orbit fixed point exists and the dominant eigenvalue is simple
)


@pytest.fixture(scope="module")
def base(set5_n12):
    m = PAPER_MASS_SETS[5]
    sol = set5_n12
    assert sol.spec == SPEC
    d = np.array([m[0], m[2], WN])
    dm = design_metrics(d, sol)
    assert dm.converged
    return sol, d, dm


def _fd(sol, d, dm, i, h):
    e = np.zeros(3)
    e[i] = h
    x0 = dm.closed_loop.fixed_point
    p = design_metrics(d + e, sol, x_guess=x0)
    q = design_metrics(d - e, sol, x_guess=x0)
    assert p.converged and q.converged
    return (float(p.lam) - float(q.lam)) / (2 * h), (float(p.cot_sim) - float(q.cot_sim)) / (2 * h)


def test_dominant_eigenvalue_is_simple_at_the_test_point(base):
    _, _, dm = base
    ev = np.asarray(dm.closed_loop.eigenvalues)
    assert float(dm.closed_loop.gap) > 0.5, ev  # far from a crossing: the formula applies
    assert abs(float(dm.lam) - np.abs(ev).max()) < 1e-9 * np.abs(ev).max()


# lambda's derivatives agree with central differences to ~1e-5 (wn) and ~1e-6
# (masses) at this point. The simulated COT's derivative has a known bias of a
# few per cent: the work integrand |u dq| has kinks that the integrator's
# steps (sized by the state error alone, simulate.py) do not resolve, so the
# derivative of the discretised work is only first-order accurate in the step
# size (docs/codesign.md). Its check is correspondingly loose.
LAM_RTOL, COT_RTOL = 1e-3, 5e-2


def test_dlambda_dwn_matches_finite_differences(base):
    sol, d, dm = base
    fd_lam, fd_cot = _fd(sol, d, dm, 2, 1e-2)
    g_lam, g_cot = float(dm.grad_lam[2]), float(dm.grad_cot_sim[2])
    assert abs(fd_lam) > 1e-3  # a real slope
    assert abs(g_lam - fd_lam) < LAM_RTOL * abs(fd_lam), (g_lam, fd_lam)
    assert abs(g_cot - fd_cot) < COT_RTOL * abs(fd_cot), (g_cot, fd_cot)


@pytest.mark.parametrize("i", [0, 1], ids=["femur", "tibia"])
def test_dlambda_dmass_matches_finite_differences_of_reoptimized_gaits(base, i):
    sol, d, dm = base
    fd_lam, fd_cot = _fd(sol, d, dm, i, 1e-3)
    g_lam, g_cot = float(dm.grad_lam[i]), float(dm.grad_cot_sim[i])
    assert abs(fd_lam) > 1e-3
    assert abs(g_lam - fd_lam) < LAM_RTOL * abs(fd_lam), (g_lam, fd_lam)
    assert abs(g_cot - fd_cot) < COT_RTOL * abs(fd_cot), (g_cot, fd_cot)


def test_outer_optimizer_descends_monotonically(base):
    sol, d, dm = base
    opts = CodesignOptions(iterations=3, step=0.01)
    r = codesign(
        Objective(weight=0.5),
        d,
        warm=sol,
        x_guess=dm.closed_loop.fixed_point,
        options=opts,
        verbose=False,
    )
    assert r.status in ("converged", "max_iterations"), r.status
    assert len(r.objective) >= 2  # at least one accepted step
    assert np.all(np.diff(r.objective) < 0), r.objective
    f0 = 0.5 * float(dm.cot_sim) + 0.5 * float(dm.lam)
    assert abs(r.objective[0] - f0) < 1e-9 * abs(f0)


def test_pareto_chains_on_an_executor_equal_the_chains_here(base):
    """Weights in contiguous chains, each warm-started within and from the
    start design at its head; as tasks (results pickled back) the same runs."""
    from concurrent.futures import ThreadPoolExecutor

    sol, d, _ = base
    weights = [0.6, 0.5, 0.4]  # chains [0.6, 0.5] and [0.4]
    kw = dict(spec=SPEC, warm=sol, options=CodesignOptions(iterations=1, step=0.01))
    here = pareto_front(weights, d, chains=2, verbose=False, **kw)
    with ThreadPoolExecutor(2) as ex:
        there = pareto_front(weights, d, chains=2, executor=ex, **kw)
    assert len(here) == len(there) == 3
    for a, b in zip(here, there, strict=True):
        assert isinstance(b.status, str) and a.status == b.status and a.trials == b.trials
        np.testing.assert_array_equal(a.designs, b.designs)
        np.testing.assert_array_equal(a.objective, b.objective)
    np.testing.assert_array_equal(here[0].designs[0], d)
    np.testing.assert_array_equal(here[1].designs[0], here[0].design)  # warm within a chain
    np.testing.assert_array_equal(here[2].designs[0], d)  # the second chain's head
    for chains in (0, 4, 1.5):
        with pytest.raises(ValueError, match="chains"):
            pareto_front(weights, d, chains=chains, **kw)


def test_cli_pareto_runs_its_chains_on_the_executor(base, tmp_path, monkeypatch, capsys):
    """``codesign --pareto 2 --workers 2``: two chains (each from --init) on the
    executor the options ask for (a thread pool stands in for the process
    pool); the chain store is gone once the front is written."""
    import contextlib
    import json
    from concurrent.futures import ThreadPoolExecutor

    from jaxbiped import distributed
    from jaxbiped.cli import main

    asked, sent = [], []

    class Pool(ThreadPoolExecutor):
        def submit(self, fn, /, *args, **kwargs):
            sent.append(args[0])  # the task run_tasks sends
            return super().submit(fn, *args, **kwargs)

    @contextlib.contextmanager
    def pool(workers=None, scheduler=None):
        asked.append((workers, scheduler))
        with Pool(workers) as ex:
            yield ex

    monkeypatch.setattr(distributed, "executor", pool)
    argv = ["codesign", "--pareto", "2", "--workers", "2", "--knots", "12", "--iterations", "1"]
    assert main([*argv, "--paper-gains", "", "--out", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert asked == [(2, None)] and len(sent) == 2
    assert out["chains"] == 2 and [p["weight"] for p in out["front"]] == [1.0, 0.0]
    for path in out["paths"]:  # both chains start at --init's default
        assert [path[0][k] for k in ("femur_mass", "tibia_mass", "wn")] == [7.0, 3.0, 100.0]
    assert (tmp_path / "codesign.json").is_file() and not (tmp_path / "pareto_chains").exists()


def test_dominant_eigen_conjugate_pair_and_gap():
    # rotation-scaling block (pair 0.9 e^{+-i}) and a real 0.5
    c, s = 0.9 * np.cos(1.0), 0.9 * np.sin(1.0)
    J = jnp.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 0.5]])
    lam, u, v, gap, ev = dominant_eigen(J)
    assert np.isclose(abs(complex(lam)), 0.9) and complex(lam).imag > 0
    assert np.isclose(float(gap), (0.9 - 0.5) / 0.9)
    np.testing.assert_allclose(np.asarray(J @ u), np.asarray(lam * u), atol=1e-12)
    np.testing.assert_allclose(np.asarray(v @ J), np.asarray(lam * v), atol=1e-12)


def test_bad_inputs_name_the_field():
    b = DesignBounds()
    with pytest.raises(ValueError, match="femur_mass"):
        b.check([0.5, 3.0, 100.0])
    with pytest.raises(ValueError, match="tibia_mass"):
        b.check([7.0, 0.9, 100.0])
    with pytest.raises(ValueError, match="torso"):
        b.check([20.0, 15.0, 100.0])
    with pytest.raises(ValueError, match="wn"):
        b.check([7.0, 3.0, 160.0])
    with pytest.raises(ValueError, match="weight"):
        Objective(weight=1.5)
    np.testing.assert_allclose(b.project([20.0, 18.0, 200.0]), [18.25, 16.25, 150.0])
    np.testing.assert_allclose(b.project([40.0, 0.0, 10.0]), [33.5, 1.0, 40.0])


@pytest.mark.parametrize(
    "argv,field",
    [
        (["--weight", "1.5"], "weight"),
        (["--init", "0.5", "3", "100"], "femur_mass"),
        (["--init", "7", "3", "200"], "wn"),
        (["--pareto", "1"], "pareto"),
        (["--workers", "2"], "--pareto"),
        (["--pareto", "3", "--chains", "4"], "--chains"),
        (["--pareto", "3", "--workers", "0"], "--workers"),
    ],
)
def test_cli_rejects_bad_input_naming_the_field(argv, field, capsys):
    from jaxbiped.cli import main

    assert main(["codesign", *argv, "--paper-gains", ""]) == 2
    assert field in capsys.readouterr().err
