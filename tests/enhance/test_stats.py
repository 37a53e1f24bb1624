"""Histogram statistics against hand values."""

import math

import cv2
import numpy as np
import pytest

from aeroinspect.enhance import contrast, entropy, histogram, image_stats
from aeroinspect.enhance.stats import fast_corner_count, mean_level


def test_entropy_is_in_nats() -> None:
    image = np.repeat(np.array([10, 20, 30, 40], np.uint8), 25).reshape(10, 10)
    assert entropy(histogram(image)) == pytest.approx(math.log(4))


def test_entropy_of_constant_image_is_zero() -> None:
    assert entropy(histogram(np.full((5, 5), 7, np.uint8))) == 0.0


def test_contrast_is_std_over_255() -> None:
    image = np.array([[0, 255]], dtype=np.uint8)  # std 127.5
    assert contrast(histogram(image)) == pytest.approx(0.5)
    rng = np.random.default_rng(0)
    noisy = rng.integers(0, 256, (50, 50)).astype(np.uint8)
    assert contrast(histogram(noisy)) == pytest.approx(noisy.std() / 255)
    assert mean_level(histogram(noisy)) == pytest.approx(noisy.mean())


def test_row_step_histogram_counts_every_nth_row() -> None:
    image = np.zeros((8, 4), np.uint8)
    image[::4] = 9
    assert histogram(image, row_step=4)[9] == 8
    assert histogram(image, row_step=4).sum() == 8


def test_fast_count_sees_corners_and_not_flat_images() -> None:
    flat = np.full((64, 64), 100, np.uint8)
    assert fast_corner_count(flat) == 0
    squares = flat.copy()
    squares[16:24, 16:24] = 200
    squares[40:48, 30:38] = 10
    # blurred: ideal edges give tied FAST scores, which non-maximum suppression drops
    assert fast_corner_count(cv2.GaussianBlur(squares, (3, 3), 0.8)) >= 8


def test_image_stats_of_colour_uses_luminance() -> None:
    grey = np.full((6, 6), 50, np.uint8)
    stats = image_stats(np.dstack([grey] * 3))
    assert stats.mean == pytest.approx(50)
    assert stats.as_dict()["fast_corners"] == 0
