"""`jaxbiped simulate` / `stability`: the gait file (time grid, optimizer COT) and bad input.

Everything here stops before any simulation, so it runs in seconds.
"""

import json
from pathlib import Path

import numpy as np
import pytest

from jaxbiped import cli

GAIT_FILE = Path(__file__).parent / "data" / "set5_gait.npz"


def _gait_arrays():
    d = np.load(GAIT_FILE)
    return {k: np.asarray(d[k]) for k in ("t", "q", "dq", "u", "cot")}


def _loaded(path, command="simulate"):
    args = cli.build_parser().parse_args([command, "--gait", str(path)])
    _, _, t, traj, cot = cli._load_or_optimize_gait(args)
    return t, traj, cot


def test_gait_file_time_grid_and_cot_are_used(tmp_path):
    a = _gait_arrays()
    # a non-uniform grid of another duration: it must come back, not a linspace over 0.6 s
    t = 0.7 * (np.linspace(0.0, 1.0, 61) ** 1.1)
    np.savez(tmp_path / "g.npz", t=t, q=a["q"], dq=a["dq"], u=a["u"], cot=a["cot"])
    for command in ("simulate", "stability"):
        t_got, traj, cot = _loaded(tmp_path / "g.npz", command)
        np.testing.assert_array_equal(t_got, t)
        assert cot == float(a["cot"])
        np.testing.assert_array_equal(traj.q, a["q"])


def test_gait_cot_from_the_metadata_beside_the_file(tmp_path):
    a = _gait_arrays()
    np.savez(tmp_path / "gait.npz", t=a["t"], q=a["q"], dq=a["dq"], u=a["u"])
    assert _loaded(tmp_path / "gait.npz")[2] is None  # no cot anywhere: none, not a guess
    (tmp_path / "gait.json").write_text(json.dumps({"solver": {"cot": 0.0688}}))
    assert _loaded(tmp_path / "gait.npz")[2] == 0.0688
    (tmp_path / "gait.json").write_text(json.dumps({"solver": {}}))
    with pytest.raises(ValueError, match="solver.cot"):
        _loaded(tmp_path / "gait.npz")


def test_the_committed_jaxbiped_set5_optimum_loads():
    root = Path(__file__).parent / "data" / "jaxbiped_set5"
    t, traj, cot = _loaded(root / "gait.npz")
    meta = json.loads((root / "gait.json").read_text())
    assert cot == pytest.approx(meta["solver"]["cot"], rel=1e-12)
    assert t.shape == (meta["spec"]["knots"] + 1,)
    assert t[-1] == pytest.approx(meta["spec"]["duration"])


@pytest.mark.parametrize("command", ["simulate", "stability"])
@pytest.mark.parametrize(
    "change, message",
    [
        ({"t": None}, "no array 't'"),
        ({"t": np.linspace(0, 0.6, 60)}, "'t' must have shape"),
        ({"t": np.linspace(0.6, 0, 61)}, "increase strictly"),
        ({"t": np.linspace(0.1, 0.7, 61)}, "start at 0"),
        ({"q": np.zeros((61, 4))}, "'q' must have shape"),
        ({"u": np.zeros((61, 4))}, "'u' must have shape"),
        ({"dq": None}, "no array 'dq'"),
    ],
)
def test_bad_gait_files_give_a_clear_error(tmp_path, capsys, command, change, message):
    a = _gait_arrays()
    a.update(change)
    np.savez(tmp_path / "bad.npz", **{k: v for k, v in a.items() if v is not None})
    assert cli.main([command, "--gait", str(tmp_path / "bad.npz")]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert cli.main([command, "--gait", str(tmp_path / "missing.npz")]) == 2
    assert "not found" in capsys.readouterr().err
    (tmp_path / "junk.npz").write_bytes(b"not a zip file")
    assert cli.main([command, "--gait", str(tmp_path / "junk.npz")]) == 2
    assert "cannot read" in capsys.readouterr().err


@pytest.mark.parametrize("wn", ["0", "-5", "60:100:0", "abc", "60:-100:5"])
def test_stability_rejects_bad_gains(capsys, wn):
    assert cli.main(["stability", "--gait", str(GAIT_FILE), "--wn", wn]) == 2
    assert "--wn" in capsys.readouterr().err


def test_simulate_rejects_bad_push_and_gain(capsys):
    assert (
        cli.main(["simulate", "--gait", str(GAIT_FILE), "--push", "hip", "--push-time", "0.6"]) == 2
    )
    assert "--push-time" in capsys.readouterr().err
    assert (
        cli.main(["simulate", "--gait", str(GAIT_FILE), "--push", "hip", "--push-time", "-0.1"])
        == 2
    )
    assert "--push-time" in capsys.readouterr().err
    assert cli.main(["simulate", "--gait", str(GAIT_FILE), "--wn", "-80"]) == 2
    assert "--wn" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        cli.main(["simulate", "--gait", str(GAIT_FILE), "--push", "elbow"])
    assert "invalid choice: 'elbow'" in capsys.readouterr().err


def test_stability_rejects_negative_warmup(capsys):
    assert (
        cli.main(["stability", "--gait", str(GAIT_FILE), "--wn", "80", "--warmup-steps", "-1"]) == 2
    )
    assert "--warmup-steps" in capsys.readouterr().err


def test_interpolation_choice_reaches_the_parser():
    for command in ("simulate", "stability"):
        args = cli.build_parser().parse_args([command, "--interpolation", "cubic"])
        assert args.interpolation == "cubic"
        with pytest.raises(SystemExit):
            cli.build_parser().parse_args([command, "--interpolation", "spline"])


@pytest.mark.parametrize("command", ["optimize", "simulate", "reproduce", "codesign"])
def test_unwritable_out_is_refused_before_any_work(command, tmp_path, monkeypatch, capsys):
    """--out is checked before the command runs: an unwritable folder gives a
    one-line error and exit code 2, and the command itself never starts."""
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    parser = cli.build_parser()
    args = parser.parse_args([command, "--out", str(blocker / "sub")])
    ran = []
    monkeypatch.setattr(cli, "build_parser", lambda: _Fixed(parser, args, ran))
    assert cli.main([command, "--out", str(blocker / "sub")]) == 2
    assert ran == []
    err = capsys.readouterr().err
    assert "--out" in err and "cannot write" in err


class _Fixed:
    """A parser whose parse gives `args` with its command replaced by a recorder."""

    def __init__(self, parser, args, ran):
        self.parser, self.args, self.ran = parser, args, ran

    def parse_args(self, argv):
        self.args.func = lambda a: self.ran.append(a) or 0
        return self.args


def test_writable_out_is_created(tmp_path):
    from jaxbiped.io import ensure_writable_dir

    out = ensure_writable_dir(tmp_path / "x" / "y")
    assert out.is_dir() and list(out.iterdir()) == []
