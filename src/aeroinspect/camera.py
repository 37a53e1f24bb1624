"""Cameras: pinhole intrinsics with radial-tangential distortion, and stereo rectification."""

from dataclasses import dataclass

import cv2
import numpy as np

from aeroinspect.errors import ConfigError


@dataclass(frozen=True)
class PinholeCamera:
    """fx, fy, cx, cy in pixels; ``distortion`` = (k1, k2, p1, p2[, k3]); ``size`` = (W, H)."""

    fx: float
    fy: float
    cx: float
    cy: float
    size: tuple[int, int]
    distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def D(self) -> np.ndarray:
        return np.asarray(self.distortion, dtype=np.float64)


@dataclass(frozen=True)
class StereoRectifier:
    """Row-aligned rectification of a stereo pair (``cv2.stereoRectify``, zero disparity at
    infinity). ``T_right_left`` maps points from the left camera frame to the right one."""

    left: PinholeCamera
    right: PinholeCamera
    T_right_left: np.ndarray

    def __post_init__(self) -> None:
        if self.left.size != self.right.size:
            raise ConfigError(
                f"stereo cameras differ in size: {self.left.size} vs {self.right.size}"
            )
        R, t = self.T_right_left[:3, :3], self.T_right_left[:3, 3:4].astype(np.float64).copy()
        R1, R2, P1, P2, _, _, _ = cv2.stereoRectify(
            self.left.K,
            self.left.D,
            self.right.K,
            self.right.D,
            self.left.size,
            R,
            t,
            flags=cv2.CALIB_ZERO_DISPARITY,
            alpha=0,
        )
        maps = [
            cv2.initUndistortRectifyMap(cam.K, cam.D, Rr, P, cam.size, cv2.CV_16SC2)
            for cam, Rr, P in ((self.left, R1, P1), (self.right, R2, P2))
        ]
        object.__setattr__(self, "_maps", maps)
        object.__setattr__(self, "P_left", P1)
        object.__setattr__(self, "P_right", P2)

    @property
    def fx(self) -> float:
        """Focal length of the rectified pair (pixels)."""
        return float(self.P_left[0, 0])

    @property
    def baseline(self) -> float:
        """Distance between the rectified optical centres (units of the extrinsics)."""
        return float(-self.P_right[0, 3] / self.P_right[0, 0])

    def rectify(self, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rectified (left, right) images, same size and dtype as the inputs."""
        (l1, l2), (r1, r2) = self._maps
        return (
            cv2.remap(left, l1, l2, cv2.INTER_LINEAR),
            cv2.remap(right, r1, r2, cv2.INTER_LINEAR),
        )
