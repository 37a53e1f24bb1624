"""APE/RPE: known answers, and every row of evo's reference table."""

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aeroinspect.cli import main
from aeroinspect.evaluation.trajectory import Alignment, ape, rpe
from aeroinspect.trajectory import Trajectory


def line_trajectory(n: int = 30) -> Trajectory:
    t = np.arange(n) * 0.1
    pos = np.stack([t, np.sin(t), 0.1 * t**2], axis=1)
    quats = Rotation.from_euler("z", t[:, None]).as_quat()
    return Trajectory(t, pos, quats)


def moved(traj: Trajectory, scale: float = 1.0) -> Trajectory:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_euler("xyz", [0.3, -0.2, 1.0]).as_matrix()
    T[:3, 3] = [1.0, -2.0, 0.5]
    poses = traj.matrices()
    poses[:, :3, 3] *= scale
    return Trajectory.from_matrices(traj.timestamps, T @ poses)


def test_flags_map_like_evo() -> None:
    assert Alignment.from_flags(True, False) is Alignment.SE3
    assert Alignment.from_flags(True, True) is Alignment.SIM3
    assert Alignment.from_flags(False, True) is Alignment.SCALE
    assert Alignment.from_flags(False, False) is Alignment.NONE


def test_alignment_removes_a_rigid_motion_and_a_scale() -> None:
    ref = line_trajectory()
    stats, *_ = ape(ref, moved(ref), Alignment.NONE)
    assert stats.rmse > 1.0
    assert ape(ref, moved(ref), Alignment.SE3)[0].rmse < 1e-9
    stats, *_ = ape(ref, moved(ref, scale=0.5), Alignment.SIM3)
    assert stats.rmse < 1e-9 and stats.scale == pytest.approx(2.0)
    assert ape(ref, moved(ref, scale=0.5), Alignment.SE3)[0].rmse > 0.1


def test_constant_offset_gives_that_error() -> None:
    ref = line_trajectory()
    offset = np.array([0.0, 0.3, 0.4])
    est = Trajectory(ref.timestamps + 0.004, ref.positions + offset, ref.quaternions)
    stats, error, *_ = ape(ref, est)
    assert stats.matched == len(ref) and np.allclose(error, 0.5)


def test_rpe_of_a_shifted_copy_is_zero_and_of_a_drift_is_not() -> None:
    ref = line_trajectory()
    assert rpe(ref, moved(ref))[0].rmse < 1e-9
    drift = Trajectory(ref.timestamps, ref.positions * 1.1, ref.quaternions)
    stats, error = rpe(ref, drift, delta=1)
    # each step 10 % too long, orientations exact: the relative error of a pair is a
    # tenth of its step, whatever the (rotation-invariant) frame it is expressed in
    expected = 0.1 * np.linalg.norm(np.diff(ref.positions, axis=0), axis=1)
    np.testing.assert_allclose(error, expected, rtol=1e-9)
    assert np.isclose(stats.rmse, np.sqrt(np.mean(expected**2)), rtol=1e-9)


def reference_rows(data: Path) -> list[tuple[list[str], list[float], int]]:
    rows = []
    for line in (data / "REFERENCE_ATE_evo.txt").read_text().splitlines():
        if not line.startswith("evo_ape"):
            continue
        parts = line.split()
        flags = [p for p in parts[4:6] if p.startswith("-")]
        numbers = [p for p in parts[4:] if not p.startswith("-") and not p.startswith("(")]
        matched = int(numbers[0].split("/")[0])
        rows.append((parts[1:4] + flags, [float(v) for v in numbers[1:6]], matched))
    return rows


def test_reproduces_every_row_of_evos_reference(
    shared_data: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Acceptance: matched count and rmse, mean, median, std, max within 1e-4."""
    data = shared_data / "traj_eval_refs"
    rows = reference_rows(data)
    assert len(rows) == 10
    for i, ((fmt, gt, est, *flags), expected, matched) in enumerate(rows):
        out = tmp_path / f"{i}.json"
        args = [
            "eval",
            "ape",
            str(data / gt),
            str(data / est),
            "-f",
            fmt,
            *flags,
            "--allow-duplicate-stamps",
            "--json",
            str(out),
        ]
        if fmt == "kitti":
            args += ["--times", str(data / "KITTI_00_gt_times.txt")]
        assert main(args) == 0, capsys.readouterr().err
        got = json.loads(out.read_text())
        assert got["matched"] == matched, (gt, est, flags)
        for key, value in zip(("rmse", "mean", "median", "std", "max"), expected, strict=True):
            assert got[key] == pytest.approx(value, abs=1e-4), (gt, est, flags, key)
