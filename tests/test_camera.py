"""Stereo rectification."""

import numpy as np
import pytest

from aeroinspect.camera import PinholeCamera, StereoRectifier
from aeroinspect.errors import ConfigError


def test_rectified_baseline_and_rows() -> None:
    cam = PinholeCamera(400.0, 400.0, 320.0, 240.0, (640, 480))
    T = np.eye(4)
    T[0, 3] = -0.12  # right camera 12 cm to the right of the left one
    rect = StereoRectifier(cam, cam, T)
    assert rect.baseline == pytest.approx(0.12)
    assert rect.fx == pytest.approx(400.0, rel=0.05)
    image = np.tile(np.arange(640, dtype=np.uint8), (480, 1))
    left, right = rect.rectify(image, image)
    assert left.shape == right.shape == (480, 640)


def test_size_mismatch() -> None:
    a = PinholeCamera(400.0, 400.0, 320.0, 240.0, (640, 480))
    b = PinholeCamera(400.0, 400.0, 320.0, 240.0, (752, 480))
    with pytest.raises(ConfigError):
        StereoRectifier(a, b, np.eye(4))
