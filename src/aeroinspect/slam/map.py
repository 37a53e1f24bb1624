"""Map points and keyframes, in arrays (ORB-SLAM's MapPoint / KeyFrame / Map)."""

from dataclasses import dataclass, field

import numpy as np


@dataclass
class KeyFrame:
    """A frame kept for the map: pose (camera to world), its keypoints (``xy``, ``scale``,
    right-image column ``u_right``, NaN without stereo, ``descriptors``) and which map point
    each keypoint observes (−1: none)."""

    id: int
    frame: int
    timestamp: float
    T_wc: np.ndarray
    point_ids: np.ndarray
    xy: np.ndarray
    scale: np.ndarray
    u_right: np.ndarray
    descriptors: np.ndarray


@dataclass
class Map:
    """Map points as growing arrays: world position, a representative descriptor, the
    keyframe that created it, and how often tracking found it when it was predicted."""

    positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    descriptors: np.ndarray = field(default_factory=lambda: np.zeros((0, 32), np.uint8))
    origin: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    visible: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    found: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    keyframes: list[KeyFrame] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.positions)

    def add_points(
        self, positions: np.ndarray, descriptors: np.ndarray, keyframe: int
    ) -> np.ndarray:
        """Append points; their new ids."""
        start = len(self.positions)
        n = len(positions)
        self.positions = np.vstack([self.positions, positions])
        self.descriptors = np.vstack([self.descriptors, descriptors])
        self.origin = np.concatenate([self.origin, np.full(n, keyframe, np.int64)])
        self.visible = np.concatenate([self.visible, np.ones(n, np.int64)])
        self.found = np.concatenate([self.found, np.ones(n, np.int64)])
        return np.arange(start, start + n)

    def local_points(self, window: int) -> np.ndarray:
        """Ids of the points observed by the last ``window`` keyframes."""
        ids = [kf.point_ids[kf.point_ids >= 0] for kf in self.keyframes[-window:]]
        return np.unique(np.concatenate(ids)) if ids else np.zeros(0, np.int64)
