"""`jaxbiped reproduce`: claims logic, resumable stages, the report, on synthetic stage results.

The real studies take minutes to hours (see the report's expected time);
here the stage computations are replaced by synthetic results, so what is
tested is everything around them: the claim checks, the stage store's
resume, failed solves kept in the tables, figures and the report file.
"""

import concurrent.futures as cf
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import median_gap, run_until_killed

from jaxbiped.model.params import PAPER_MASS_SETS
from jaxbiped.studies import claims as cl
from jaxbiped.studies import repro_stages, reproduce
from jaxbiped.studies.repro_config import SETS, ReproConfig, expected_seconds
from jaxbiped.studies.repro_store import StageStore

REPRODUCE_WORKER = Path(__file__).parent / "scripts" / "reproduce_worker.py"
KILLS = 8  # at most: kills 0-6 stages apart reach the figures after the 18 stages

TINY = ReproConfig(
    knots=12,
    exempt=2,
    gains=(60.0, 80.0, 100.0),
    energy_gains=(60.0, 100.0),
    energy_steps=2,
    warmup_steps=2,
    push_steps=4,
    lqr_steps=3,
    femur_masses=(6.0, 7.0, 8.0),
    tibia_masses=(3.0, 4.0, 5.0),
    starts=2,
)


def _gaits(cots, failed=()):
    return {
        k: dict(converged=k not in failed, cot=c, status="failed" if k in failed else "converged")
        for k, c in cots.items()
    }


def _row(wn, lam, cot, found=True, step=0.6):
    return dict(wn=wn, **{"lambda": lam}, cot_sim=cot, fixed_point_found=found, step_length_m=step)


# ---------------------------------------------------------------- claims


def test_lowest_cot_verdicts():
    assert cl.lowest_cot(_gaits({1: 0.1, 5: 0.07, 3: 0.09})).verdict == cl.REPRODUCED
    c = cl.lowest_cot(_gaits({1: 0.05, 5: 0.07}))
    assert c.verdict == cl.NOT_REPRODUCED and "set 1" in c.evidence
    # a failed set is neither the winner nor dropped silently
    c = cl.lowest_cot(_gaits({1: 0.01, 5: 0.07}, failed=(1,)))
    assert c.verdict == cl.REPRODUCED and "failed: [1]" in c.evidence
    assert cl.lowest_cot(_gaits({1: 0.1, 5: 0.07}, failed=(5,))).verdict == cl.INCONCLUSIVE


def test_pareto_mask_against_brute_force(rng):
    x, y = rng.random(40), rng.random(40)
    mask = cl.pareto_mask(x, y)
    for i in range(40):
        dominated = any(
            x[j] <= x[i] and y[j] <= y[i] and (x[j] < x[i] or y[j] < y[i]) for j in range(40)
        )
        assert mask[i] == (not dominated)
    assert cl.pareto_mask([1, 1], [2, 2]).all()  # ties dominate nothing


def test_pareto_sets_and_fastest_convergence():
    closed = {
        2: [_row(60, 0.2, 0.30), _row(80, 0.25, 0.25)],
        3: [_row(60, 0.4, 0.20)],
        5: [_row(60, 0.6, 0.10)],
        1: [
            _row(60, 0.5, 0.35),
            _row(80, 0.1, 0.9, found=False),  # no fixed point: ignored
            _row(100, 0.05, -3.0, step=-0.2),
        ],  # an orbit stepping backwards: ignored
        4: [_row(60, 0.7, 0.40)],
    }
    assert cl.pareto_sets(closed).verdict == cl.REPRODUCED
    assert cl.fastest_convergence(closed).verdict == cl.REPRODUCED
    closed[4] = [_row(60, 0.1, 0.40)]
    assert cl.pareto_sets(closed).verdict == cl.NOT_REPRODUCED
    assert cl.fastest_convergence(closed).verdict == cl.NOT_REPRODUCED
    assert cl.pareto_sets({k: [] for k in SETS}).verdict == cl.INCONCLUSIVE


def _sweep(link, masses, cots, converged=None):
    col = {"femur": 0, "tibia": 2}[link]
    rows = []
    for m in masses:
        r = [7.0, 7.0, 3.0, 3.0, 0.0]
        r[col] = r[col + 1] = m
        r[4] = 70 - sum(r[:4])
        rows.append(r)
    conv = [True] * len(masses) if converged is None else converged
    return dict(masses=rows, cot=list(cots), converged=conv)


def test_leg_mass_trends():
    m = [3.0, 4.0, 5.0, 6.0, 7.0]
    lin = _sweep("tibia", m, [0.05 + 0.004 * x for x in m])
    assert cl.linear_in_tibia(lin).verdict == cl.REPRODUCED
    zigzag = _sweep("tibia", m, [0.05, 0.09, 0.05, 0.09, 0.05])
    assert cl.linear_in_tibia(zigzag).verdict == cl.NOT_REPRODUCED
    falling = _sweep("tibia", m, [0.09 - 0.004 * x for x in m])
    assert cl.linear_in_tibia(falling).verdict == cl.NOT_REPRODUCED
    flat = _sweep("femur", m, [0.06, 0.061, 0.0605, 0.0602, 0.0608])
    assert cl.flat_in_femur(flat).verdict == cl.REPRODUCED
    steep = _sweep("femur", m, [0.04, 0.05, 0.06, 0.07, 0.08])
    assert cl.flat_in_femur(steep).verdict == cl.NOT_REPRODUCED
    # failed points are not fitted; too few converged points: inconclusive
    few = _sweep("femur", m, [0.06] * 5, converged=[True, False, False, False, True])
    assert cl.flat_in_femur(few).verdict == cl.INCONCLUSIVE


def test_cot_monotone_in_wn_and_lqr():
    down = {k: [_row(100, 0.5, 0.1), _row(60, 0.5, 0.3), _row(80, 0.5, 0.2)] for k in SETS}
    assert cl.cot_decreasing_in_wn(down).verdict == cl.REPRODUCED  # rows need not be sorted
    down[3] = [_row(60, 0.5, 0.3), _row(80, 0.5, 0.35)]
    c = cl.cot_decreasing_in_wn(down)
    assert c.verdict == cl.NOT_REPRODUCED and "[3]" in c.evidence
    assert repro_stages.steps_before_fall([False, False, False, True, True]) == 3
    assert repro_stages.steps_before_fall([False, False]) is None
    assert cl.lqr_falls({5: dict(steps_before_fall=4)}).verdict == cl.REPRODUCED
    assert cl.lqr_falls({5: dict(steps_before_fall=None)}).verdict == cl.NOT_REPRODUCED
    assert cl.lqr_falls({5: dict(steps_before_fall=1)}).verdict == cl.NOT_REPRODUCED


# ---------------------------------------------------------------- config


def test_config_validation_names_the_field():
    with pytest.raises(ValueError, match="ReproConfig.gains"):
        ReproConfig(gains=())
    with pytest.raises(ValueError, match="ReproConfig.knots"):
        ReproConfig(knots=5)
    with pytest.raises(ValueError, match="ReproConfig.tibia_masses"):
        ReproConfig(tibia_masses=(30.0,))
    with pytest.raises(ValueError, match="ReproConfig.sweep_anchor"):
        ReproConfig(sweep_anchor=7)
    with pytest.raises(ValueError, match="ReproConfig.starts"):
        ReproConfig(starts=0)
    for m in ReproConfig.full().femur_sweep() + ReproConfig.full().tibia_sweep():
        assert sum(m) == pytest.approx(70.0) and m[0] == m[1] and m[2] == m[3]
    assert expected_seconds(ReproConfig.quick()) < expected_seconds(ReproConfig.full())
    with pytest.raises(ValueError, match="config"):
        reproduce("unused", config="quick")


# ---------------------------------------------------------------- stage store


def test_stage_store_resumes_and_rekeys(tmp_path):
    calls = []
    s = StageStore(tmp_path, progress=False)
    assert s.run("a", "k1", lambda: calls.append(1) or {"x": [1.0, float("nan")]})["x"][0] == 1.0
    s2 = StageStore(tmp_path, progress=False)
    assert s2.run("a", "k1", lambda: calls.append(2) or {})["x"][0] == 1.0
    assert calls == [1] and s2.loaded == ["a"]
    s2.run("a", "k2", lambda: calls.append(3) or {"x": [2.0]})  # another grid: recomputed
    assert calls == [1, 3]
    with pytest.raises(RuntimeError):
        s2.run("b", "k", lambda: (_ for _ in ()).throw(RuntimeError("killed")))
    assert not s2.path("b").exists()  # an interrupted stage leaves nothing behind
    assert not [p for p in (tmp_path / "stages").iterdir() if p.name.startswith(".")]


# ---------------------------------------------------------------- reproduce, synthetic stages

PAPER_MASSES_5 = PAPER_MASS_SETS[5]
PAPER_LIKE = {1: 0.099, 2: 0.0996, 3: 0.0861, 4: 0.0853, 5: 0.0705}


class FakeStages:
    """Synthetic stage results with the real functions' shapes; counts calls."""

    def __init__(self, failed_set=None, explode_on=None):
        self.calls, self.failed_set, self.explode_on = [], failed_set, explode_on

    def solve_set(self, cfg, k):
        self.calls.append(("gait", k))
        n = cfg.knots
        conv = k != self.failed_set
        rec = dict(
            masses=[1.0] * 5,
            status="converged" if conv else "max_iterations",
            converged=conv,
            iterations=100 + k,
            cot=PAPER_LIKE[k],
            cot_unregularised=PAPER_LIKE[k] * 0.99,
            max_violation=1e-9 if conv else 1e-2,
            solve_seconds=1.0,
            compile_seconds=0.0,
            t=np.linspace(0, 0.6, n + 1).tolist(),
            q=np.zeros((n + 1, 5)).tolist(),
            dq=np.zeros((n + 1, 5)).tolist(),
            u=np.zeros((n, 4)).tolist(),
        )
        return rec, object()

    def closed_loop(self, cfg, rec):
        k = PAPER_LIKE_BY_COT[rec["cot"]]
        self.calls.append(("closed", k))
        if k == self.explode_on:
            raise KeyboardInterrupt("simulated kill")
        rows = []
        for wn in cfg.gains:
            r = _row(wn, 0.2 + 0.05 * k + 0.001 * wn, rec["cot"] * (3 - wn / 100))
            r.update(
                hold="still",
                fixed_point_residual=1e-12,
                step_duration_s=0.6,
                early_work_fraction=0.2,
                walk_from_nominal_fell=False,
                early_fraction=0.1,
                walk_from_nominal_cot=[rec["cot"] * 1.1],
                walk_from_nominal_duration_s=[0.6],
            )
            for p in ("hip", "knee", "torso"):
                r.update(
                    {
                        f"push_{p}_fell_at_step": None,
                        f"push_{p}_final_error": 1e-4,
                        f"push_{p}_recovered": True,
                        f"push_{p}_decay": r["lambda"],
                    }
                )
            rows.append(r)
        return rows

    def multistart_set(self, cfg, k):
        self.calls.append(("multistart", k))
        rec, _ = FakeStages(self.failed_set).solve_set(cfg, k)
        per_start = [
            dict(start=i, status=rec["status"], accepted=rec["converged"], optimum=0)
            for i in range(cfg.starts)
        ]
        if not rec["converged"]:
            return dict(
                per_start=per_start,
                optima=[],
                chosen=None,
                rule="no start converged",
                chosen_gait=None,
                chosen_closed=[],
                solve_seconds=1.0,
            )
        best = dict(rec, cot=rec["cot"] * 0.9)
        rows = FakeStages().closed_loop(cfg, rec)
        for r in rows:
            r["lambda"] *= 0.5
        summary = dict(
            gains=list(cfg.gains),
            **{"lambda": [r["lambda"] for r in rows]},
            cot_sim=[r["cot_sim"] for r in rows],
            walks=[True] * len(rows),
            stable=[True] * len(rows),
            recovered={p: [True] * len(rows) for p in ("hip", "knee", "torso")},
            walks_stably=True,
        )
        optimum = dict(
            rank=0,
            starts=list(range(cfg.starts)),
            cot=best["cot"],
            cot_unregularised=best["cot"],
            traits=dict(hyperextended=False),
            closed_loop=summary,
        )
        return dict(
            per_start=per_start,
            optima=[optimum],
            chosen=0,
            rule="lowest walking",
            chosen_gait=best,
            chosen_closed=rows,
            solve_seconds=1.0,
        )

    def energy_traces(self, cfg, rec):
        self.calls.append(("energy",))
        t = np.linspace(0, 1.2, 20)
        return [
            dict(
                wn=wn,
                t=t.tolist(),
                energy=(300 + t).tolist(),
                work=(wn * t).tolist(),
                fell=False,
                cot_per_step=[0.1, 0.1],
            )
            for wn in cfg.energy_gains
        ]

    def lqr_walk(self, cfg, rec):
        self.calls.append(("lqr",))
        return dict(
            steps=cfg.lqr_steps,
            steps_before_fall=2,
            fell=[False, False, True],
            step_duration=[0.6, 0.61, 0.4],
            cot_per_step=[0.1, 0.2, 0.3],
        )

    def mass_sweep(self, cfg, masses, anchor, out_dir=None, progress=True):
        self.calls.append(("sweep",))
        rows = [
            dict(
                masses=m,
                status="converged" if i else "max_iterations",
                converged=bool(i),
                iterations=10,
                cot=0.05 + 0.002 * m[2],
                start="warm",
            )
            for i, m in enumerate(masses)
        ]
        return dict(
            masses=[r["masses"] for r in rows],
            converged=[r["converged"] for r in rows],
            cot=[r["cot"] for r in rows],
            rows=rows,
            wall_seconds=1.0,
            compile_seconds=0.0,
        )


PAPER_LIKE_BY_COT = {v: k for k, v in PAPER_LIKE.items()}


STAGE_FUNCTIONS = (
    "solve_set",
    "closed_loop",
    "multistart_set",
    "energy_traces",
    "lqr_walk",
    "mass_sweep",
)


def _install(monkeypatch, fake):
    for name in STAGE_FUNCTIONS:
        monkeypatch.setattr(repro_stages, name, getattr(fake, name))


def test_reproduce_report_and_resume(tmp_path, monkeypatch):
    fake = FakeStages(failed_set=4, explode_on=3)
    _install(monkeypatch, fake)
    with pytest.raises(KeyboardInterrupt):
        reproduce(tmp_path, config=TINY, progress=False)
    done = sorted(p.name for p in (tmp_path / "stages").glob("*.json"))
    assert done == ["closed_loop_set1.json", "closed_loop_set2.json"] + [
        f"gait_set{k}.json" for k in SETS
    ]

    fake2 = FakeStages(failed_set=4)
    _install(monkeypatch, fake2)
    res = reproduce(tmp_path, config=TINY, progress=False)
    # finished stages were loaded, not recomputed; the failed set's closed loop is skipped;
    # the anchor's gait is re-solved once (in memory) to warm-start the sweeps
    assert fake2.calls == [
        ("closed", 3),
        ("closed", 5),
        *[("multistart", k) for k in SETS],
        ("energy",),
        ("lqr",),
        ("gait", 5),
        ("sweep",),
        ("sweep",),
    ]
    text = (tmp_path / "report.md").read_text()
    assert "| 4 | 5/5/5/5/50 | max_iterations |" in text and "failed" in text  # failed set kept
    assert "Set 4: skipped" in text
    assert f"## Best of {TINY.starts} starts" in text
    assert "verdict (chosen optima)" in text
    chosen = {c.text: c.verdict for c in res["claims_chosen"]}
    assert set(chosen) == {c.text for c in res["claims"]}
    for fig in ("fig2", "fig3", "fig4", "fig5", "fig7", "fig8", "fig9", "fig10", "fig12"):
        assert f"figures/{fig}" in text
        png = next((tmp_path / "figures").glob(f"{fig}_*.png"))
        assert png.read_bytes()[:4] == b"\x89PNG"
    verdicts = {c.text: c.verdict for c in res["claims"]}
    assert len(verdicts) == 8 and set(verdicts.values()) <= {
        cl.REPRODUCED,
        cl.NOT_REPRODUCED,
        cl.INCONCLUSIVE,
    }
    assert all(c.text in text for c in res["claims"])

    fake3 = FakeStages(failed_set=4)
    _install(monkeypatch, fake3)
    reproduce(tmp_path, config=TINY, progress=False)
    assert fake3.calls == []  # everything loaded
    saved = json.loads((tmp_path / "stages" / "gait_set4.json").read_text())
    assert saved["result"]["converged"] is False


class ClosedLoopFails(FakeStages):
    """`FakeStages` whose closed loop of set 3 raises."""

    def closed_loop(self, cfg, rec):
        if PAPER_LIKE_BY_COT[rec["cot"]] == 3:
            raise RuntimeError("set 3 broke")
        return super().closed_loop(cfg, rec)


def test_reproduce_on_an_executor_equals_the_in_process_run(tmp_path, monkeypatch):
    """The independent stages on an executor (threads here, so that the
    synthetic stages are seen by the workers): a stage that raises is named,
    the others are saved, a rerun runs only it, and the stages and report
    equal the in-process run's."""
    _install(monkeypatch, FakeStages(failed_set=4))
    reproduce(tmp_path / "here", config=TINY, progress=False)

    _install(monkeypatch, ClosedLoopFails(failed_set=4))
    with cf.ThreadPoolExecutor(2) as ex:
        with pytest.raises(RuntimeError, match="closed_loop_set3: RuntimeError: set 3 broke"):
            reproduce(tmp_path / "pool", config=TINY, progress=False, executor=ex)
    saved = {p.name for p in (tmp_path / "pool" / "stages").glob("*.json")}
    assert "closed_loop_set3.json" not in saved
    assert {"closed_loop_set5.json", "multistart_set3.json", "gait_set4.json"} <= saved

    fake = FakeStages(failed_set=4)
    _install(monkeypatch, fake)
    with cf.ThreadPoolExecutor(2) as ex:
        reproduce(tmp_path / "pool", config=TINY, progress=False, executor=ex)
    # the failed stage, then the stages after the batches; the anchor's gait
    # is re-solved in memory for the sweeps' warm start, as after a resume
    assert fake.calls == [("closed", 3), ("energy",), ("lqr",), ("gait", 5), ("sweep",), ("sweep",)]
    names = sorted(p.name for p in (tmp_path / "here" / "stages").glob("*.json"))
    assert sorted(p.name for p in (tmp_path / "pool" / "stages").glob("*.json")) == names
    for name in names:
        a = json.loads((tmp_path / "pool" / "stages" / name).read_text())
        b = json.loads((tmp_path / "here" / "stages" / name).read_text())
        assert a["key"] == b["key"] and a["result"] == b["result"], name
    assert _report_lines(tmp_path / "pool") == _report_lines(tmp_path / "here")
    assert not (tmp_path / "pool" / "stages" / "tasks").exists() or not any(
        (tmp_path / "pool" / "stages" / "tasks").rglob("*.npz")
    )


def test_stage_tasks_run_in_worker_processes(tmp_path, capsys):
    """`run_stages` on a real process pool: the tasks and `run_stage` pickle
    (by reference), the results come back as the stage files; `--workers`
    below 1 is refused with a one-line error."""
    from jaxbiped.cli import main
    from jaxbiped.distributed import local_pool
    from jaxbiped.studies.repro_stages import steps_before_fall
    from jaxbiped.studies.repro_tasks import run_stages

    store = StageStore(tmp_path, progress=False)
    walks = {"a": [False, False, True], "b": [False]}
    items = [(n, "k", "steps_before_fall", (fell,)) for n, fell in walks.items()]
    with local_pool(1) as pool:
        out = run_stages(store, "t", items, pool, progress=False)
    assert out == {n: steps_before_fall(fell) for n, fell in walks.items()}
    assert out["a"] == 2 and out["b"] is None
    assert json.loads(store.path("a").read_text())["result"] == 2
    assert main(["reproduce", "--workers", "0", "--out", str(tmp_path / "r")]) == 2
    assert "--workers must be >= 1" in capsys.readouterr().err


def _report_lines(out):
    # the compute-time line says which stages this invocation loaded and how long each took
    text = (out / "report.md").read_text()
    return [ln for ln in text.splitlines() if not ln.startswith("Compute time:")]


def test_killed_reproduce_resumes_without_losing_stages(tmp_path):
    """`reproduce` in a subprocess, killed (SIGKILL) at seeded random moments
    several times and resumed each time: every finished stage survives as
    written, none is computed twice, and the final stages, report and figures
    equal an uninterrupted run's. The stage computations are the synthetic
    ones above (the real ones take minutes each): what is killed is the stage
    store, the report and the figures around them."""
    cmd = [sys.executable, str(REPRODUCE_WORKER)]
    whole = tmp_path / "whole"
    run_until_killed(cmd + [str(whole)], None, whole, "**/*")
    gap = median_gap((whole / "stages").glob("*.json"))
    out = tmp_path / "killed"
    rng = np.random.default_rng(11)
    stamps: dict = {}

    def run(kill_after=None):
        # timed from the first new file of any kind: a stage, a figure, the report
        killed = run_until_killed(cmd + [str(out)], None, out, "**/*", kill_after)
        for f in (out / "stages").glob("*.json"):
            stamp = f.stat().st_mtime_ns
            assert stamps.setdefault(f.name, stamp) == stamp, f"{f.name} was computed twice"
        return killed

    kills = 0
    for _ in range(KILLS):
        killed = run(float(rng.uniform(0.0, 6 * gap)))
        kills += killed
        if not killed:
            break
    else:
        run()
    assert kills >= 2, kills
    names = sorted(p.name for p in (whole / "stages").glob("*.json"))
    assert sorted(p.name for p in (out / "stages").glob("*.json")) == names
    for name in names:
        a = json.loads((out / "stages" / name).read_text())
        b = json.loads((whole / "stages" / name).read_text())
        assert a["key"] == b["key"] and a["result"] == b["result"], name
        assert (out / "stages" / name).stat().st_mtime_ns == stamps[name]
    assert _report_lines(out) == _report_lines(whole)
    figures = sorted(p.name for p in (whole / "figures").glob("*.png"))
    assert figures and sorted(p.name for p in (out / "figures").glob("*.png")) == figures


# ---------------------------------------------------------------- one real stage


def test_lqr_stage_on_a_real_gait():
    """The LQR stage on the IPOPT set-5 optimum (N = 60), walked from the
    optimum's own first state: the first simulated step reproduces the
    optimized step (its duration T and its COT, up to the collocation error
    of N = 60 against the adaptive simulation), and the record is plain data."""
    data = np.load(Path(__file__).parent / "data" / "set5_gait.npz")
    rec = dict(
        masses=list(PAPER_MASSES_5),
        t=data["t"].tolist(),
        q=data["q"].tolist(),
        dq=data["dq"].tolist(),
        u=data["u"].tolist(),
    )
    cfg = ReproConfig(lqr_steps=2)
    out = repro_stages.lqr_walk(cfg, rec)
    json.dumps(out)  # JSON-ready
    assert out["steps"] == 2 and len(out["fell"]) == len(out["step_duration"]) == 2
    assert not out["fell"][0]
    T = float(data["t"][-1])
    assert abs(out["step_duration"][0] - T) < 0.01 * T, (out["step_duration"], T)
    assert abs(out["cot_per_step"][0] - float(data["cot"])) < 0.05 * float(data["cot"])
    # the count of steps before a fall agrees with the per-step record
    assert (out["steps_before_fall"] is None) == (not any(out["fell"]))


def test_energy_stage_on_a_real_gait():
    """Fig. 8's data: one PFL step of the set-5 optimum; time increases, work accrues, energy finite."""
    data = np.load(Path(__file__).parent / "data" / "set5_gait.npz")
    rec = dict(
        masses=list(PAPER_MASSES_5),
        t=data["t"].tolist(),
        q=data["q"].tolist(),
        dq=data["dq"].tolist(),
        u=data["u"].tolist(),
    )
    (tr,) = repro_stages.energy_traces(ReproConfig(energy_gains=(80.0,), energy_steps=1), rec)
    json.dumps(tr)
    t, w, e = (np.asarray(tr[k]) for k in ("t", "work", "energy"))
    assert t.size > 10 and np.all(np.diff(t) > 0)
    assert np.all(np.diff(w) >= -1e-9) and w[-1] > 0
    assert np.all(np.isfinite(e))
