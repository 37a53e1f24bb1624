"""An asset frame from a fiducial marker (OpenCV's ArUco): a square marker at a known
place on the asset gives every inspection of it the same coordinates.

Each tracked frame in which the marker is seen gives its pose in the odometry's world
frame, ``T_wm = T_wc · T_cm`` (``T_cm`` by ``cv2.solvePnP`` with ``SOLVEPNP_IPPE_SQUARE``
on the four corners, refined to sub-pixel). A sighting counts when the marker's side
spans at least ``min_px`` pixels, where its corners are accurate to a small share of it.
The marker's pose is the median of the sightings' positions and the mean of their
rotations (scipy's ``Rotation.mean``); the asset frame is then
``T_wa = T_wm · T_am⁻¹`` with ``T_am`` the marker's pose on the asset (identity: the
marker's own frame: x to the right, y up, z out of the marker)."""

from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from aeroinspect.errors import ConfigError, InputError

DICTIONARIES = ("DICT_4X4_50", "DICT_5X5_100", "DICT_6X6_250", "DICT_APRILTAG_36h11")


@dataclass(frozen=True)
class Marker:
    """Marker ``id`` of ``dictionary`` with a black square ``side`` m wide, at
    ``T_asset_marker`` on the asset."""

    id: int
    side: float
    dictionary: str = "DICT_4X4_50"
    T_asset_marker: np.ndarray = field(default_factory=lambda: np.eye(4))
    min_px: float = 40.0

    def __post_init__(self) -> None:
        if self.dictionary not in DICTIONARIES:
            raise ConfigError(
                f"unknown marker dictionary {self.dictionary!r}: one of {', '.join(DICTIONARIES)}"
            )
        if not self.side > 0 or self.id < 0:
            raise ConfigError(
                f"a marker needs an id ≥ 0 and a side > 0 m, got {self.id}, {self.side}"
            )


def parse_marker(text: str) -> Marker:
    """``ID:SIDE`` or ``ID:SIDE:DICTIONARY`` (side in metres), as ``--fiducial`` takes it."""
    parts = text.split(":")
    try:
        if len(parts) not in (2, 3):
            raise ValueError
        marker_id, side = int(parts[0]), float(parts[1])
    except ValueError:
        raise ConfigError(
            f"--fiducial {text!r}: expected ID:SIDE[:DICTIONARY] (side in m), e.g. 7:0.4"
        ) from None
    return Marker(marker_id, side, *parts[2:])


class AssetFrame:
    """Collects the marker's sightings over a flight (:meth:`add`) and gives the asset
    frame (:meth:`transform`)."""

    def __init__(self, marker: Marker, K: np.ndarray) -> None:
        self.marker, self.K = marker, np.asarray(K, float)
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, marker.dictionary))
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        self._detector = cv2.aruco.ArucoDetector(dictionary, params)
        s = marker.side / 2
        self._corners = np.array([[-s, s, 0], [s, s, 0], [s, -s, 0], [-s, -s, 0]], float)
        self.sightings: list[tuple[int, np.ndarray]] = []  # (frame, T_wm)
        self._pose: np.ndarray | None = None  # marker_pose() of the sightings so far

    def seen(self, grey: np.ndarray) -> np.ndarray | None:
        """``T_cm`` of the marker in this (rectified, grey) image, or None when it is not
        seen or spans under ``min_px`` pixels."""
        corners, ids, _ = self._detector.detectMarkers(grey)
        if ids is None:
            return None
        hits = np.flatnonzero(ids.ravel() == self.marker.id)
        if len(hits) != 1:  # absent, or seen twice (a copy somewhere: not trusted)
            return None
        px = corners[hits[0]].reshape(4, 2).astype(np.float64)
        if np.linalg.norm(np.roll(px, 1, axis=0) - px, axis=1).min() < self.marker.min_px:
            return None
        ok, rvec, tvec = cv2.solvePnP(self._corners, px, self.K, None,
                                      flags=cv2.SOLVEPNP_IPPE_SQUARE)  # fmt: skip
        if not ok:
            return None
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = cv2.Rodrigues(rvec)[0], tvec.ravel()
        return T

    def add(self, frame: int, T_wc: np.ndarray | None, grey: np.ndarray) -> bool:
        """Look for the marker in a tracked frame (``T_wc`` its pose; None: not tracked,
        nothing to add); whether it was seen."""
        if T_wc is None:
            return False
        T_cm = self.seen(grey)
        if T_cm is None:
            return False
        self.sightings.append((frame, T_wc @ T_cm))
        self._pose = None
        return True

    def marker_pose(self) -> np.ndarray:
        """The marker in the odometry's world frame: the median position and the mean
        rotation of the sightings."""
        if self._pose is not None:
            return self._pose.copy()
        if not self.sightings:
            m = self.marker
            raise InputError(
                f"the fiducial {m.id} ({m.dictionary}) was never seen at ≥ {m.min_px:g} px "
                "in a tracked frame: no asset frame"
            )
        poses = np.array([T for _, T in self.sightings])
        T = np.eye(4)
        T[:3, :3] = Rotation.from_matrix(poses[:, :3, :3]).mean().as_matrix()
        T[:3, 3] = np.median(poses[:, :3, 3], axis=0)
        self._pose = T
        return T.copy()

    def transform(self) -> np.ndarray:
        """``T_aw``: the odometry's world frame into the asset's."""
        T_wa = self.marker_pose() @ np.linalg.inv(self.marker.T_asset_marker)
        return np.linalg.inv(T_wa)

    def summary(self) -> dict:
        """Sightings and their spread about the estimate (m, deg)."""
        if not self.sightings:
            return {"sightings": 0}
        T = self.marker_pose()
        poses = np.array([P for _, P in self.sightings])
        spread = np.linalg.norm(poses[:, :3, 3] - T[:3, 3], axis=1)
        angles = Rotation.from_matrix(poses[:, :3, :3] @ T[:3, :3].T).magnitude()
        return {
            "sightings": len(self.sightings),
            "frames": [f for f, _ in self.sightings],
            "position_spread_m": float(np.median(spread)),
            "rotation_spread_deg": float(np.degrees(np.median(angles))),
        }
