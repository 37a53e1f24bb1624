"""EuRoC stereo: calibration, rectification, bad folders."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from aeroinspect.datasets.euroc import EurocStereo, read_sensor
from aeroinspect.errors import InputError


def test_sensor_yaml(shared_data: Path) -> None:
    cam, T_BS = read_sensor(shared_data / "euroc_v101_micro/mav0/cam0/sensor.yaml")
    assert (cam.fx, cam.fy, cam.cx, cam.cy) == (458.654, 457.296, 367.215, 248.375)
    assert cam.size == (752, 480) and len(cam.distortion) == 4
    assert np.allclose(T_BS[3], [0, 0, 0, 1])


def test_rectified_pair_is_row_aligned(shared_data: Path) -> None:
    pairs = EurocStereo.open(shared_data / "euroc_v101_micro")
    assert len(pairs) == 50
    assert pairs.rectifier.baseline == pytest.approx(0.110, abs=0.002)  # EuRoC's ~11 cm
    left, right = pairs.pair(0)
    orb = cv2.ORB_create(1000)
    k1, d1 = orb.detectAndCompute(left, None)
    k2, d2 = orb.detectAndCompute(right, None)
    matches = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(d1, d2)
    dy = np.array([k1[m.queryIdx].pt[1] - k2[m.trainIdx].pt[1] for m in matches])
    dx = np.array([k1[m.queryIdx].pt[0] - k2[m.trainIdx].pt[0] for m in matches])
    good = np.abs(dy) < 5
    assert good.mean() > 0.6 and np.median(np.abs(dy[good])) < 0.8
    assert np.median(dx[good]) > 0  # points sit further left in the right image
    raw_left, _ = pairs.pair(0, rectified=False)
    assert raw_left.shape == left.shape


def test_bad_folders(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="cam0 and cam1"):
        EurocStereo.open(tmp_path)
    (tmp_path / "mav0/cam0/data").mkdir(parents=True)
    (tmp_path / "mav0/cam1").mkdir(parents=True)
    (tmp_path / "mav0/cam0/sensor.yaml").write_text("%YAML:1.0\nintrinsics: [1, 2]\n")
    with pytest.raises(InputError, match=r"not an EuRoC sensor\.yaml"):
        EurocStereo.open(tmp_path)


def _row_offsets(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    """Row offsets (px) of ORB matches between the images, corners refined to a sub-pixel
    (ORB's own corners sit on whole pixels of level 0)."""
    orb = cv2.ORB_create(1000)
    k1, d1 = orb.detectAndCompute(left, None)
    k2, d2 = orb.detectAndCompute(right, None)
    matches = cv2.BFMatcher(cv2.NORM_HAMMING, crossCheck=True).match(d1, d2)
    level0 = [m for m in matches if k1[m.queryIdx].octave == 0 == k2[m.trainIdx].octave]
    p1 = np.float32([k1[m.queryIdx].pt for m in level0]).reshape(-1, 1, 2)
    p2 = np.float32([k2[m.trainIdx].pt for m in level0]).reshape(-1, 1, 2)
    near = np.abs(p1[:, 0, 1] - p2[:, 0, 1]) < 5  # the wrong matches aside
    p1, p2 = np.ascontiguousarray(p1[near]), np.ascontiguousarray(p2[near])
    stop = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 30, 0.01)
    cv2.cornerSubPix(left, p1, (5, 5), (-1, -1), stop)
    cv2.cornerSubPix(right, p2, (5, 5), (-1, -1), stop)
    return p1[:, 0, 1] - p2[:, 0, 1]


def test_rectification_aligns_rows_to_a_third_of_a_pixel_at_the_calibrated_baseline(
    shared_data: Path,
) -> None:
    """Median row offset of sub-pixel matches ≤ 0.3 px on rectified pairs (0.15–0.17 px
    measured on frames 0, 25, 49; 2.1 px on the raw pair 0); the rectified baseline is
    the one sensor.yaml's two extrinsics give, within 1 mm."""
    root = shared_data / "euroc_v101_micro"
    pairs = EurocStereo.open(root)
    _, T_BS0 = read_sensor(root / "mav0/cam0/sensor.yaml")
    _, T_BS1 = read_sensor(root / "mav0/cam1/sensor.yaml")
    baseline = np.linalg.norm((np.linalg.inv(T_BS1) @ T_BS0)[:3, 3])
    assert abs(pairs.rectifier.baseline - baseline) <= 1e-3
    for i in (0, 25, 49):
        dy = _row_offsets(*pairs.pair(i))
        assert len(dy) >= 30 and np.median(np.abs(dy)) <= 0.3, (i, np.median(np.abs(dy)))
    raw = _row_offsets(*pairs.pair(0, rectified=False))
    assert np.median(np.abs(raw)) > 1.0  # what the rectification removes
