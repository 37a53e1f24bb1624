"""``aeroinspect eval``: one-line errors, plots, JSON."""

import json
from pathlib import Path

import numpy as np

from aeroinspect.trajectory import Trajectory, write_tum


def write_pair(tmp_path: Path) -> tuple[Path, Path]:
    t = np.arange(40) * 0.05
    ref = Trajectory(t, np.stack([t, t**2, 0 * t], 1), np.tile([0, 0, 0, 1.0], (40, 1)))
    est = Trajectory(t, ref.positions * 0.5 + 1.0, ref.quaternions)
    write_tum(tmp_path / "gt.txt", ref)
    write_tum(tmp_path / "est.txt", est)
    return tmp_path / "gt.txt", tmp_path / "est.txt"


def test_ape_with_sim3_plot_and_json(run, tmp_path: Path) -> None:
    gt, est = write_pair(tmp_path)
    result = run(
        "eval", "ape", gt, est, "-as", "--plot", tmp_path / "p.png", "--json", tmp_path / "a.json"
    )
    assert result.code == 0, result.err
    stats = json.loads((tmp_path / "a.json").read_text())
    assert stats["rmse"] < 1e-9 and abs(stats["scale"] - 2.0) < 1e-9
    assert stats["alignment"] == "sim3" and (tmp_path / "p.png").stat().st_size > 10_000


def test_rpe_runs(run, tmp_path: Path) -> None:
    gt, est = write_pair(tmp_path)
    result = run("eval", "rpe", gt, est, "--delta", "2", "--json", tmp_path / "r.json")
    assert result.code == 0, result.err
    assert json.loads((tmp_path / "r.json").read_text())["matched"] == 40


def test_bad_inputs_are_one_line(run, tmp_path: Path) -> None:
    gt, est = write_pair(tmp_path)
    (tmp_path / "bad.txt").write_text("0 0 0 0 0 0 0 1\n0 1 0 0 0 0 0 1\n")
    far = tmp_path / "far.txt"
    far.write_text("1000 0 0 0 0 0 0 1\n1001 0 0 0 0 0 0 1\n")
    for args, match in [
        (["ape", gt, tmp_path / "missing.txt"], "no such file"),
        (["ape", gt, tmp_path / "bad.txt"], "bad.txt:2: duplicate timestamp"),
        (["ape", gt, far], "no matching timestamps"),
        (["ape", gt, est, "-f", "bag"], "unknown format"),
        (["ape", gt, est, "--relation", "yaw"], "unknown relation"),
        (["rpe", gt, est, "--delta-unit", "s"], "unknown delta unit"),
    ]:
        result = run("eval", *args, "--json", tmp_path / "x.json")
        assert result.code == 2, (args, result.err)
        assert result.err.count("\n") == 1 and match in result.err, result.err
    assert not (tmp_path / "x.json").exists()


def test_table_of_two_result_files(run, tmp_path: Path) -> None:
    """Medians per cell over the runs of both files; '*' where a run of the cell failed,
    '-' where most did; the average row only over the sequences every method finished."""
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text(json.dumps({"runs": [
        {"sequence": "MH01", "method": "afe", "rmse": 0.02},
        {"sequence": "MH01", "method": "afe", "rmse": 0.04},
        {"sequence": "MH01", "method": "orb", "rmse": 0.05},
        {"sequence": "MH01", "method": "orb", "rmse": None},
    ]}))  # fmt: skip
    b.write_text(json.dumps([
        {"sequence": "MH01", "method": "afe", "rmse": 0.09},
        {"sequence": "V101", "method": "afe", "rmse": 0.1},
        {"sequence": "V101", "method": "orb", "rmse": None},
        {"sequence": "V101", "method": "orb", "rmse": None},
        {"sequence": "V101", "method": "orb", "rmse": 0.2},
    ]))  # fmt: skip
    r = run("eval", "table", a, b)
    assert r.code == 0, r.err
    assert r.out.splitlines() == [
        "| sequence | afe | orb |",
        "| --- | --- | --- |",
        "| MH01 | 0.040 | 0.050* |",
        "| V101 | 0.100 | - |",
        "| average (1) | 0.040 | 0.050 |",
    ]
    (tmp_path / "c.json").write_text('[{"sequence": "X", "method": "afe"}]')
    r = run("eval", "table", a, tmp_path / "c.json")
    assert r.code == 2 and "c.json: record 0 lacks sequence, method or rmse" in r.err
