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
