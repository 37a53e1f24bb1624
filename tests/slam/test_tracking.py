"""Stereo tracking: the still EuRoC drone, a rendered room with known poses, and loss."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from aeroinspect.camera import CameraRig, PinholeCamera
from aeroinspect.datasets.base import Frame
from aeroinspect.datasets.detect import open_dataset
from aeroinspect.datasets.euroc import write_euroc
from aeroinspect.datasets.room import Room, RoomSequence, loop_path
from aeroinspect.datasets.synthetic import inspection_scene
from aeroinspect.evaluation.trajectory import Alignment, ape
from aeroinspect.slam.system import run_mono, run_stereo


@pytest.mark.parametrize("frontend", ["orb", "afe"])
def test_still_euroc_drone(shared_data: Path, frontend: str) -> None:
    """Acceptance: ≥ 100 inlier map points in every frame, drift < 1 cm, never lost."""
    result = run_stereo(open_dataset(shared_data / "euroc_v101_micro"), frontend)
    assert result.lost_at is None and len(result.trajectory) == 50
    assert min(row["inliers"] for row in result.stats) >= 100
    drift = np.linalg.norm(result.trajectory.positions - result.trajectory.positions[0], axis=1)
    assert drift.max() < 0.01


def textures(shared_data: Path) -> list[np.ndarray]:
    files = [
        *sorted((shared_data / "lowlight_lime_real/images").glob("*.png"))[:2],
        sorted((shared_data / "tum_rgbd_snippets/fr2_desk_10hz_20f/rgb").glob("*.png"))[0],
        sorted((shared_data / "kitti_odom_snippets/KITTI_sequence_1/image_l").glob("*.png"))[0],
        sorted((shared_data / "euroc_v101_micro/mav0/cam0/data").glob("*.png"))[0],
    ]
    return [cv2.equalizeHist(cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)) for f in files]


@pytest.fixture(scope="module")
def room_path() -> tuple[np.ndarray, np.ndarray, float]:
    """300 frames at 20 Hz, 180° of yaw, 5.3 m."""
    t, poses = loop_path(frames=300, rate=20.0, yaw_total=np.pi)
    length = float(np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1).sum())
    assert length >= 5.0
    return t, poses, length


def room(shared_data: Path, room_path, gain: float = 1.0, noise: float = 0.0) -> RoomSequence:
    t, poses, _ = room_path
    camera = PinholeCamera(376.0, 376.0, 376.0, 240.0, (752, 480))
    return RoomSequence(Room(textures(shared_data)), camera, 0.05, t, poses, gain, noise)


@pytest.mark.slow
def test_rendered_room_ate_under_one_percent(shared_data: Path, room_path) -> None:
    """Acceptance: stereo RMS ATE under 1 % of the path in a room papered with photographs."""
    sequence = room(shared_data, room_path)
    result = run_stereo(sequence, "orb")
    assert result.lost_at is None and len(result.trajectory) == 300
    stats, *_ = ape(sequence.groundtruth, result.trajectory, Alignment.SE3)
    assert stats.rmse < 0.01 * room_path[2]


@pytest.mark.slow
def test_dark_room_orb_fails_afe_tracks(shared_data: Path, room_path) -> None:
    """Acceptance: at intensity × 0.05 + noise σ = 2, ``orb`` loses track or never starts,
    ``afe`` tracks ≥ 95 % of the frames."""
    sequence = room(shared_data, room_path, gain=0.05, noise=2.0)
    plain = run_stereo(sequence, "orb")
    assert plain.lost_at is not None or len(plain.trajectory) == 0
    ours = run_stereo(sequence, "afe")
    assert len(ours.trajectory) >= 0.95 * len(sequence)


def test_loss_is_reported_and_the_trajectory_stops(run, tmp_path: Path) -> None:
    cam = PinholeCamera(400.0, 400.0, 320.0, 240.0, (640, 480))
    T = np.eye(4)
    T[0, 3] = -0.1
    scene = inspection_scene(480, 720, seed=5)
    frames = []
    for i in range(5):
        if i < 3:
            left = np.ascontiguousarray(scene[:, 40 + i : 680 + i])
            right = np.ascontiguousarray(scene[:, 28 + i : 668 + i])  # 12 px disparity
        else:
            left = right = np.full((480, 640), 90, np.uint8)  # the lights went out
        frames.append(Frame(i, 0.05 * i, left, right))
    write_euroc(tmp_path / "seq", frames, CameraRig(cam, 20.0, cam, T))
    out = tmp_path / "traj.txt"
    result = run("slam", "run", tmp_path / "seq", "-o", out, "--frontend", "orb")
    assert result.code == 2 and "tracking lost at frame 3" in result.err
    lines = [ln for ln in out.read_text().splitlines() if not ln.startswith("#")]
    assert len(lines) == 3
    assert (
        run("slam", "run", tmp_path / "seq", "-o", out, "--frontend", "orb", "--allow-lost").code
        == 0
    )


@pytest.mark.parametrize("frontend", ["orb", "afe"])
def test_monocular_kitti(shared_data: Path, frontend: str) -> None:
    """Acceptance: all 51 frames tracked; Sim(3) RMS ATE under 1 % of the 60 m path."""
    sequence = open_dataset(shared_data / "kitti_odom_snippets/KITTI_sequence_1")
    result = run_mono(sequence, frontend)
    assert result.lost_at is None and len(result.trajectory) == 51
    path = np.linalg.norm(np.diff(sequence.groundtruth.positions, axis=0), axis=1).sum()
    stats, *_ = ape(sequence.groundtruth, result.trajectory, Alignment.SIM3)
    assert path > 55 and stats.rmse < 0.01 * path


@pytest.mark.parametrize("frontend", ["orb", "afe"])
def test_monocular_tum(shared_data: Path, frontend: str) -> None:
    """Acceptance: ≥ 18 of 20 frames tracked (keypoints undistorted), Sim(3) ATE ≤ 3 cm."""
    sequence = open_dataset(shared_data / "tum_rgbd_snippets/fr2_desk_10hz_20f")
    result = run_mono(sequence, frontend)
    assert len(result.trajectory) >= 18
    stats, *_ = ape(sequence.groundtruth, result.trajectory, Alignment.SIM3, max_diff=0.02)
    assert stats.rmse <= 0.03


def test_slam_run_mono_cli(run, shared_data: Path, tmp_path: Path) -> None:
    import json

    result = run(
        "slam",
        "run",
        shared_data / "tum_rgbd_snippets/fr2_desk_10hz_20f",
        "-o",
        tmp_path / "t.txt",
        "--json",
        tmp_path / "s.json",
        "--frontend",
        "orb",
    )
    assert result.code == 0, result.err
    summary = json.loads((tmp_path / "s.json").read_text())
    assert summary["mode"] == "mono" and summary["ate_alignment"] == "sim3"
    assert summary["tracked"] >= 18 and summary["ate_rmse"] <= 0.03
    stereo = run(
        "slam",
        "run",
        shared_data / "tum_rgbd_snippets/fr2_desk_10hz_20f",
        "-o",
        tmp_path / "t2.txt",
        "--stereo",
    )
    assert stereo.code == 2 and "no right camera" in stereo.err


def test_ablation_table(run, shared_data: Path, tmp_path: Path) -> None:
    import json

    result = run(
        "slam",
        "ablation",
        shared_data / "tum_rgbd_snippets/fr2_desk_10hz_20f",
        "--frontends",
        "orb,th",
        "--runs",
        "2",
        "--json",
        tmp_path / "a.json",
    )
    assert result.code == 0, result.err
    assert result.out.splitlines()[0] == "| sequence | orb | th |"
    records = json.loads((tmp_path / "a.json").read_text())["runs"]
    assert len(records) == 4 and {r["method"] for r in records} == {"orb", "th"}
    assert all(r["rmse"] is not None and r["rmse"] < 0.1 for r in records)
    bad = run("slam", "ablation", shared_data / "euroc_v101_micro", "--frontends", "sift")
    assert bad.code == 2 and "unknown front end" in bad.err
