"""The numba kernels: ORB's orientation as OpenCV computes it."""

import cv2
import numpy as np
import pytest

from aeroinspect.features._kernels import centroid_angles, disc_half_widths, fast_scores


def test_disc_is_symmetric() -> None:
    umax = disc_half_widths(15)
    assert umax[0] == 15 and umax[15] == 3
    disc = {(u, v) for v in range(-15, 16) for u in range(-umax[abs(v)], umax[abs(v)] + 1)}
    assert disc == {(v, u) for u, v in disc}  # unchanged by a 90° rotation


def test_angles_equal_opencv_orb(real_frames) -> None:
    image = real_frames["tum"]
    kps = [k for k in cv2.ORB_create(500).detect(image) if k.octave == 0]
    xy = np.rint(cv2.KeyPoint_convert(kps)).astype(np.int32)
    padded = cv2.copyMakeBorder(image, 15, 15, 15, 15, cv2.BORDER_REFLECT_101)
    ours = centroid_angles(padded, 15, xy[:, 0].copy(), xy[:, 1].copy(), disc_half_widths(15))
    diff = np.abs((ours - np.array([k.angle for k in kps]) + 180) % 360 - 180)
    assert len(kps) > 50 and diff.max() < 0.05


def test_angle_of_a_bright_right_half_is_zero() -> None:
    image = np.zeros((41, 41), np.uint8)
    image[:, 21:] = 200
    padded = cv2.copyMakeBorder(image, 15, 15, 15, 15, cv2.BORDER_REFLECT_101)
    angle = centroid_angles(
        padded, 15, np.array([20], np.int32), np.array([20], np.int32), disc_half_widths(15)
    )
    assert abs(angle[0]) < 1e-3 or abs(angle[0] - 360) < 1e-3


@pytest.mark.parametrize("threshold", [5, 20, 60])
def test_fast_scores_equal_opencvs_responses(real_frames, threshold: int) -> None:
    for image in real_frames.values():
        kps = cv2.FastFeatureDetector_create(threshold, True).detect(image)
        xy = np.asarray(cv2.KeyPoint_convert(kps)).astype(np.int32)
        got = fast_scores(image, xy[:, 0].copy(), xy[:, 1].copy())
        assert len(kps) > 50
        np.testing.assert_array_equal(got, [k.response for k in kps])
