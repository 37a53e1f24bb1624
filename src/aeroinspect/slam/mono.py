"""Monocular tracking: two-view initialisation, then the stereo tracker's machinery with
new points triangulated between consecutive keyframes (ORB-SLAM's CreateNewMapPoints).

Poses are known up to one global scale (the initial median depth is 1). Frames seen while
the initialiser waited for enough parallax are given poses afterwards by PnP against the
new map (``TrackResult.backfill``).
"""

from dataclasses import dataclass, replace

import cv2
import numpy as np

from aeroinspect.features import (
    Runner,
    descriptor_matches,
    rotation_consistent,
    row_distances,
)
from aeroinspect.features._kernels import best_two_per_row, epipolar_candidates
from aeroinspect.features.frame import StereoFrame
from aeroinspect.slam.frame import StereoCamera
from aeroinspect.slam.geometry import CHI2_2DOF, from_rvec, invert, project
from aeroinspect.slam.initializer import initialise
from aeroinspect.slam.map import KeyFrame
from aeroinspect.slam.tracking import State, StereoTracker, TrackerConfig, TrackResult


def make_mono_frame(
    runner: Runner,
    K: np.ndarray,
    D: np.ndarray,
    image: np.ndarray,
    index: int,
    timestamp: float,
) -> StereoFrame:
    """Features with undistorted keypoint positions; no depth."""
    _, feats = runner(image)
    if len(feats) and np.any(D):
        xy = cv2.undistortPoints(feats.xy.reshape(-1, 1, 2).astype(np.float64), K, D, P=K)
        feats = replace(feats, xy=xy.reshape(-1, 2).astype(np.float32))
    return StereoFrame(index, timestamp, feats, np.full((len(feats), 3), np.nan))


@dataclass(frozen=True)
class MonoResult(TrackResult):
    backfill: tuple[tuple[int, np.ndarray], ...] = ()


def _matches(
    a: StereoFrame, b: StereoFrame, ratio: float = 0.9, window: float = np.inf
) -> np.ndarray:
    """Initialisation matches (ORB-SLAM's SearchForInitialization): ratio test, keypoints
    at most ``window`` px apart, orientations consistent."""
    pairs, _ = descriptor_matches(a.features.descriptors, b.features.descriptors, ratio=ratio)
    if len(pairs) == 0:
        return pairs
    shift = np.linalg.norm(a.features.xy[pairs[:, 0]] - b.features.xy[pairs[:, 1]], axis=1)
    pairs = pairs[shift <= window]
    return pairs[rotation_consistent(a.features.angle[pairs[:, 0]], b.features.angle[pairs[:, 1]])]


class MonoTracker(StereoTracker):
    """``min_parallax_deg`` of the initial pair: 2° (ORB-SLAM uses 1°; on TUM fr2/desk at
    10 Hz 1° starts from a weak map, 7 mm against 35 mm ATE). ``min_points`` triangulated
    for the initial map: 75 (ORB-SLAM3 takes 50; on KITTI_sequence_1 with `afe` a 57-point
    map from frames 0–1 lost track at the next frame). ``init_window``: initialisation
    matches lie at most this many px apart (ORB-SLAM's search window of 100): without it,
    look-alikes of repetitive texture far apart along an epipolar line triangulate close
    to the cameras with a large spurious parallax, and on the rendered room two frames
    1.4 cm apart (true parallax near 0.5°) gave a map of 151 such points and 1.2 m ATE
    over 300 frames."""

    mono = True
    fixed_keyframes = 2  # monocular: two held keyframes fix the gauge and the scale
    min_observers = 3  # keyframes, as ORB-SLAM asks of monocular points

    def __init__(
        self,
        camera: StereoCamera,
        config: TrackerConfig = TrackerConfig(),
        min_matches: int = 100,
        max_wait: int = 30,
        min_parallax_deg: float = 2.0,
        min_points: int = 75,
        init_window: float = 100.0,
    ) -> None:
        super().__init__(camera, config)
        self.min_matches, self.max_wait, self.min_points = min_matches, max_wait, min_points
        self.min_parallax_deg, self.init_window = min_parallax_deg, init_window
        self._reference: StereoFrame | None = None
        self._waiting: list[StereoFrame] = []

    def _initialise(self, frame: StereoFrame) -> TrackResult:
        ref = self._reference
        if ref is None or frame.index - ref.index > self.max_wait:
            self._reference, self._waiting = frame, []
            return MonoResult(State.INITIALISING, None, 0, 0, False)
        pairs = _matches(ref, frame, window=self.init_window)
        if len(pairs) < self.min_matches:
            self._reference, self._waiting = frame, []
            return MonoResult(State.INITIALISING, None, len(pairs), 0, False)
        p1 = ref.features.xy[pairs[:, 0]].astype(np.float64)
        p2 = frame.features.xy[pairs[:, 1]].astype(np.float64)
        init = initialise(
            p1,
            p2,
            self.K,
            min_points=self.min_points,
            min_parallax_deg=self.min_parallax_deg,
        )
        if init is None:
            self._waiting.append(frame)
            return MonoResult(State.INITIALISING, None, len(pairs), 0, False)
        kept = pairs[init.matches]
        ids = self.map.add_points(init.points, frame.features.descriptors[kept[:, 1]], 0)
        self._T_cw = np.eye(4)
        self._insert_plain(ref, kept[:, 0], ids)
        T21 = np.eye(4)
        T21[:3, :3], T21[:3, 3] = init.R, init.t
        self._T_cw = T21
        self._insert_plain(frame, kept[:, 1], ids)
        self._motion, self._time = None, frame.timestamp
        self._ref_inliers = self._last_inliers = len(ids)
        self.state = State.TRACKING
        backfill = [(ref.index, np.eye(4))]
        for waiting in self._waiting:
            pose = self._locate(waiting)
            if pose is not None:
                backfill.append((waiting.index, pose))
        self._reference, self._waiting = None, []
        return MonoResult(
            State.TRACKING,
            invert(T21),
            len(pairs),
            len(ids),
            True,
            "init",
            None,
            backfill=tuple(backfill),
        )

    def _insert_plain(self, frame: StereoFrame, kp: np.ndarray, ids: np.ndarray) -> None:
        """A keyframe without new points or bundle adjustment (the initial pair)."""
        self.map.keyframes.append(self._keyframe(frame, kp, ids))

    def _locate(self, frame: StereoFrame) -> np.ndarray | None:
        """Pose of a frame by descriptor matching to all map points and PnP-RANSAC."""
        pairs, _ = descriptor_matches(
            self.map.descriptors,
            frame.features.descriptors,
            ratio=0.8,
            max_distance=self.config.max_hamming,
        )
        if len(pairs) < self.config.min_inliers:
            return None
        X, uv = self.map.positions[pairs[:, 0]], frame.features.xy[pairs[:, 1]].astype(np.float64)
        ok, rvec, tvec, _ = cv2.solvePnPRansac(
            X, uv, self.K, None, reprojectionError=3.0, iterationsCount=200, flags=cv2.SOLVEPNP_EPNP
        )
        if not ok:
            return None
        est = self._pose(frame, from_rvec(rvec, tvec), pairs[:, 0], pairs[:, 1])
        return invert(est.T_cw) if est.inliers >= self.config.min_inliers else None

    def _epipolar_pairs(
        self, prev: KeyFrame, kf: KeyFrame, free_old: np.ndarray, free_new: np.ndarray
    ) -> np.ndarray:
        """Matches of unclaimed keypoints between two keyframes, searched along epipolar
        lines: within 2·scale px of the line, Hamming ≤ 50, best under 0.7 × second best."""
        T = invert(kf.T_wc) @ prev.T_wc  # previous camera frame into the new one
        tx = np.array([[0, -T[2, 3], T[1, 3]], [T[2, 3], 0, -T[0, 3]], [-T[1, 3], T[0, 3], 0]])
        Kinv = np.linalg.inv(self.K)
        F = Kinv.T @ tx @ T[:3, :3] @ Kinv
        h_old = np.column_stack([prev.xy[free_old], np.ones(len(free_old))])
        lines = np.ascontiguousarray(h_old @ F.T)  # epipolar lines in the new keyframe
        xy = kf.xy[free_new].astype(np.float64)
        reach = 2.0 * kf.scale[free_new].astype(np.float64)
        pi, pj = epipolar_candidates(lines, xy[:, 0].copy(), xy[:, 1].copy(), reach)
        none = np.zeros((0, 2), np.int64)
        if len(pi) == 0:
            return none
        ham = row_distances(prev.descriptors[free_old[pi]], kf.descriptors[free_new[pj]]).astype(
            np.float64
        )
        best, first, second = best_two_per_row(pi, pj, ham, len(free_old))
        ok = (first <= 50) & (first < 0.7 * second)
        cand = np.flatnonzero(ok)
        cand = cand[np.lexsort((first[cand], best[cand]))]  # one old keypoint per new one
        unique = np.ones(len(cand), bool)
        unique[1:] = best[cand][1:] != best[cand][:-1]
        cand = cand[unique]
        return np.stack([cand, best[cand]], axis=1)

    def _new_points(self, frame: StereoFrame, kf: KeyFrame) -> None:
        """Triangulate unclaimed keypoints matched with each keyframe of the local window
        (the last ``local_window``), newest first: ORB-SLAM's CreateNewMapPoints searches
        the keyframe's neighbours in the covisibility graph. Against the previous keyframe
        alone KITTI_sequence_1 gave 0.306 / 0.066 m Sim(3) ATE (`afe` / `orb`), against
        the window's five 0.205 / 0.046 m (before local BA held the earlier keyframes)."""
        for prev in self.map.keyframes[-1 : -self.config.local_window - 1 : -1]:
            self._triangulate_with(frame, kf, prev)

    def _triangulate_with(self, frame: StereoFrame, kf: KeyFrame, prev: KeyFrame) -> None:
        """Triangulate unclaimed keypoints of ``kf`` matched with keyframe ``prev``."""
        free_new = np.flatnonzero(kf.point_ids < 0)
        free_old = np.flatnonzero(prev.point_ids < 0)
        if len(free_new) < 8 or len(free_old) < 8:
            return
        pairs = self._epipolar_pairs(prev, kf, free_old, free_new)
        if len(pairs) == 0:
            return
        i_old, i_new = free_old[pairs[:, 0]], free_new[pairs[:, 1]]
        T1, T2 = invert(prev.T_wc), invert(kf.T_wc)
        X = cv2.triangulatePoints(
            self.K @ T1[:3],
            self.K @ T2[:3],
            prev.xy[i_old].T.astype(np.float64),
            kf.xy[i_new].T.astype(np.float64),
        )
        X = (X[:3] / X[3]).T
        good = np.ones(len(X), bool)
        for T, xy, scale in (
            (T1, prev.xy[i_old], prev.scale[i_old]),
            (T2, kf.xy[i_new], kf.scale[i_new]),
        ):
            uv, z = project(T, X, self.K)
            good &= (z > 0) & (np.sum((uv - xy) ** 2, axis=1) / scale**2 < CHI2_2DOF)
        c1, c2 = prev.T_wc[:3, 3], kf.T_wc[:3, 3]
        r1, r2 = X - c1, X - c2
        cos = np.sum(r1 * r2, axis=1) / (np.linalg.norm(r1, axis=1) * np.linalg.norm(r2, axis=1))
        good &= cos < np.cos(np.radians(1.0))
        if not good.any():
            return
        ids = self.map.add_points(X[good], frame.features.descriptors[i_new[good]], kf.id)
        prev.point_ids[i_old[good]] = ids
        kf.point_ids[i_new[good]] = ids
