"""Stereo rectification."""

import cv2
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


def test_an_already_rectified_pair_is_passed_through_unchanged() -> None:
    from aeroinspect.sim.glide import stereo_rig

    rect = stereo_rig().rectifier()
    assert rect.identity
    rng = np.random.default_rng(0)
    left, right = (rng.integers(0, 256, (480, 752), dtype=np.uint8) for _ in range(2))
    out_left, out_right = rect.rectify(left, right)
    assert out_left is left and out_right is right
    (l1, l2), _ = rect._maps  # the remap it skips maps every pixel onto itself
    np.testing.assert_array_equal(cv2.remap(left, l1, l2, cv2.INTER_LINEAR), left)
    cam = PinholeCamera(376.0, 376.0, 375.5, 239.5, (752, 480), (0.01, 0.0, 0.0, 0.0))
    T = np.eye(4)
    T[0, 3] = -0.05
    assert not StereoRectifier(cam, cam, T).identity  # distortion: the remap is needed
