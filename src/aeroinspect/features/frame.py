"""One frame's features with the stereo depth of those the pair matched: what the stereo
odometry tracks (:mod:`aeroinspect.slam.frame` makes it) and what the detector's
localisation reads depth from (:mod:`aeroinspect.detect.localise`). It lives here, below
both branches, so that neither imports the other."""

from dataclasses import dataclass

import numpy as np

from aeroinspect.features.orb import Features


@dataclass(frozen=True)
class StereoFrame:
    """``points_c (N, 3) float``: camera-frame positions of the keypoints with a stereo
    match within the odometry's depth limit (NaN rows otherwise)."""

    index: int
    timestamp: float
    features: Features
    points_c: np.ndarray

    @property
    def has_depth(self) -> np.ndarray:
        """``(N,) bool``: the keypoints with a stereo depth."""
        return np.isfinite(self.points_c[:, 2])
