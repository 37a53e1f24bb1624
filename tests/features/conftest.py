"""Real frames for the feature tests."""

from pathlib import Path

import cv2
import numpy as np
import pytest


def _grey(path: Path) -> np.ndarray:
    image = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    assert image is not None, path
    return image


@pytest.fixture(scope="session")
def real_frames(shared_data: Path) -> dict[str, np.ndarray]:
    """One textured frame from each real sequence, at 752×480 (TUM and KITTI resized)."""
    euroc = sorted((shared_data / "euroc_v101_micro/mav0/cam0/data").glob("*.png"))[0]
    tum = sorted((shared_data / "tum_rgbd_snippets/fr2_desk_10hz_20f/rgb").glob("*.png"))[0]
    kitti = sorted((shared_data / "kitti_odom_snippets/KITTI_sequence_1/image_l").glob("*.png"))[0]
    return {
        "euroc": _grey(euroc),
        "tum": cv2.resize(_grey(tum), (752, 480)),
        "kitti": cv2.resize(_grey(kitti), (752, 480)),
    }
