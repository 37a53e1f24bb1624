"""Trajectory files: round trips and one-line errors naming file and line."""

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aeroinspect.errors import InputError
from aeroinspect.trajectory import (
    Trajectory,
    read_euroc_csv,
    read_kitti,
    read_trajectory,
    read_tum,
    write_tum,
)


def random_trajectory(n: int = 50, seed: int = 0) -> Trajectory:
    rng = np.random.default_rng(seed)
    stamps = 1403715273.262143 + np.cumsum(rng.uniform(0.01, 0.1, n))
    return Trajectory(
        stamps, rng.normal(0, 3, (n, 3)), Rotation.random(n, random_state=seed).as_quat()
    )


def test_tum_round_trip_is_exact(tmp_path: Path) -> None:
    traj = random_trajectory()
    write_tum(tmp_path / "t.txt", traj)
    back = read_tum(tmp_path / "t.txt")
    for field in ("timestamps", "positions", "quaternions"):
        np.testing.assert_array_equal(getattr(back, field), getattr(traj, field))


def test_matrices_round_trip() -> None:
    traj = random_trajectory(10)
    again = Trajectory.from_matrices(traj.timestamps, traj.matrices())
    np.testing.assert_allclose(again.matrices(), traj.matrices(), atol=1e-12)


def test_euroc_csv_converts_ns_and_quaternion_order(tmp_path: Path) -> None:
    path = tmp_path / "data.csv"
    path.write_text(
        "#timestamp,px,py,pz,qw,qx,qy,qz\n1403715273262142976,1,2,3,1,0,0,0\n"
        "1403715273312142976,1.5,2,3,0,1,0,0,9,9\n"
    )
    traj = read_euroc_csv(path)
    assert traj.timestamps[1] - traj.timestamps[0] == pytest.approx(0.05)
    np.testing.assert_array_equal(traj.quaternions, [[0, 0, 0, 1], [1, 0, 0, 0]])
    assert read_trajectory(path, "euroc").positions[1, 0] == 1.5


def test_kitti_poses_with_and_without_times(tmp_path: Path) -> None:
    path = tmp_path / "poses.txt"
    path.write_text("1 0 0 0 0 1 0 0 0 0 1 0\n1 0 0 1 0 1 0 0 0 0 1 2\n")
    assert read_kitti(path).timestamps.tolist() == [0.0, 0.1]
    (tmp_path / "times.txt").write_text("0.0\n0.25\n")
    traj = read_kitti(path, tmp_path / "times.txt")
    assert traj.timestamps.tolist() == [0.0, 0.25] and traj.positions[1].tolist() == [1, 0, 2]


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("1 0 0 0 0 0 0 1\n0.5 0 0 0 0 0 0 1\n", r"t\.txt:2: unsorted timestamp 0\.5"),
        ("1 0 0 0 0 0 0 1\n1 0 0 0 0 0 0 1\n", r"t\.txt:2: duplicate timestamp 1\.0"),
        ("1 0 nan 0 0 0 0 1\n", r"t\.txt:1: NaN"),
        ("# header\n1 0 0 0 0 0 1\n", r"t\.txt:2: 7 columns, expected 8"),
        ("1 0 0 0 0 0 0 x\n", r"t\.txt:1: not a number"),
        ("1 0 0 0 0 0 0 0\n", r"t\.txt:1: zero quaternion"),
        ("# only a comment\n", r"t\.txt: no poses"),
    ],
)
def test_bad_tum_files(tmp_path: Path, text: str, match: str) -> None:
    (tmp_path / "t.txt").write_text(text)
    with pytest.raises(InputError, match=match):
        read_tum(tmp_path / "t.txt")


def test_duplicates_can_be_kept_explicitly(tmp_path: Path) -> None:
    (tmp_path / "t.txt").write_text("1 0 0 0 0 0 0 1\n1 1 0 0 0 0 0 1\n2 0 0 0 0 0 0 1\n")
    assert len(read_tum(tmp_path / "t.txt", allow_duplicates=True)) == 3


def test_bad_kitti_files(tmp_path: Path) -> None:
    (tmp_path / "p.txt").write_text("2 0 0 0 0 1 0 0 0 0 1 0\n")
    with pytest.raises(InputError, match=r"p\.txt:1: rotation part is not a rotation"):
        read_kitti(tmp_path / "p.txt")
    (tmp_path / "q.txt").write_text("1 0 0 0 0 1 0 0 0 0 1 0\n")
    (tmp_path / "times.txt").write_text("0\n1\n")
    with pytest.raises(InputError, match="2 timestamps for 1 poses"):
        read_kitti(tmp_path / "q.txt", tmp_path / "times.txt")
    with pytest.raises(InputError, match="no such file"):
        read_kitti(tmp_path / "missing.txt")


def test_path_length_and_a_time_window() -> None:
    from aeroinspect.trajectory import Trajectory

    t = np.arange(5, dtype=float)
    pos = np.c_[[0, 1, 1, 1, 4], [0, 0, 2, 2, 2], np.zeros(5)].astype(float)
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (5, 1))
    traj = Trajectory(t, pos, quats)
    assert traj.path_length() == 6.0
    window = traj.between(1.0, 3.0)
    np.testing.assert_array_equal(window.timestamps, [1, 2, 3])
    assert window.path_length() == 2.0
