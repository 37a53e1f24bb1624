"""Checkerboard calibration on rendered views with known intrinsics and distortion."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from aeroinspect.calibration import board_points, calibrate, calibrate_stereo
from aeroinspect.camera import rig_from_mapping
from aeroinspect.config import load_yaml
from aeroinspect.datasets.synthetic import checkerboard_view
from aeroinspect.errors import InputError

K = np.array([[420.0, 0.0, 330.0], [0.0, 415.0, 236.0], [0.0, 0.0, 1.0]])
D = np.array([-0.25, 0.08, 0.001, -0.0005, 0.0])
SIZE = (640, 480)


def poses(n: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [
        (
            rng.uniform(-0.5, 0.5, 3) * [1, 1, 0.4],
            np.array([rng.uniform(-0.12, 0.02), rng.uniform(-0.1, 0.0), rng.uniform(0.35, 0.6)]),
        )
        for _ in range(n)
    ]


@pytest.fixture(scope="module")
def views() -> list[np.ndarray]:
    return [checkerboard_view(K, D, SIZE, r, t) for r, t in poses(10)]


def test_board_points() -> None:
    pts = board_points((3, 2), 0.5)
    assert pts.shape == (6, 3) and pts[1].tolist() == [0.5, 0, 0] and pts[3].tolist() == [0, 0.5, 0]


def test_recovers_intrinsics_within_half_a_percent(views: list[np.ndarray]) -> None:
    cal = calibrate(views, (9, 6), 0.03)
    cam = cal.rig.left
    for got, true in zip(
        (cam.fx, cam.fy, cam.cx, cam.cy), (420.0, 415.0, 330.0, 236.0), strict=True
    ):
        assert abs(got / true - 1) < 0.005
    assert cal.rms < 0.5 and len(cal.used) == 10
    assert cam.distortion[0] == pytest.approx(-0.25, abs=0.02)


def test_cli_writes_cam_yaml(run, tmp_path: Path, views: list[np.ndarray]) -> None:
    for i, view in enumerate(views):
        cv2.imwrite(str(tmp_path / f"{i:02d}.png"), view)
    (tmp_path / "out").mkdir()
    result = run(
        "calibrate",
        *sorted(tmp_path.glob("*.png")),
        "--board",
        "9x6",
        "--square",
        "0.03",
        "-o",
        tmp_path / "out" / "CAM.yaml",
        "--plot",
        tmp_path / "out" / "c.png",
    )
    assert result.code == 0, result.err
    rig = rig_from_mapping(load_yaml(tmp_path / "out" / "CAM.yaml"), "CAM.yaml")
    assert abs(rig.left.fx / 420 - 1) < 0.005 and rig.left.size == SIZE
    assert (tmp_path / "out" / "c.png").stat().st_size > 10_000


def test_stereo_recovers_the_baseline() -> None:
    T = np.eye(4)
    T[0, 3] = -0.06  # right camera 6 cm to the right
    left, right = [], []
    for r, t in poses(8, seed=1):
        left.append(checkerboard_view(K, D, SIZE, r, t))
        right.append(checkerboard_view(K, D, SIZE, r, t + T[:3, 3]))
    cal, _, rms = calibrate_stereo(left, right, (9, 6), 0.03)
    assert cal.rig.T_right_left[0, 3] == pytest.approx(-0.06, abs=0.002)
    assert rms < 0.5


def test_too_few_views(run, tmp_path: Path) -> None:
    blank = np.full((120, 160), 128, np.uint8)
    with pytest.raises(InputError, match="found in 0 of 2"):
        calibrate([blank, blank], (9, 6), 0.03)
    cv2.imwrite(str(tmp_path / "a.png"), blank)
    for args, match in [
        (["--board", "9by6"], "COLSxROWS"),
        (["--board", "9x6", "--square", "-1"], "positive"),
    ]:
        result = run(
            "calibrate", tmp_path / "a.png", "--square", "0.03", *args, "-o", tmp_path / "C.yaml"
        )
        assert result.code == 2 and match in result.err and result.err.count("\n") == 1
    assert not (tmp_path / "C.yaml").exists()
