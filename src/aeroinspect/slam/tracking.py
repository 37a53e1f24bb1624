"""Stereo tracking: motion model → projection search → robust pose; keyframes and points.

Per frame (ORB-SLAM's Tracking, stereo case):

1. Predict the pose with a constant-velocity model and project the local map (points of
   the last ``local_window`` keyframes) into the frame.
2. Match each projected point to the keypoint of least Hamming distance within
   ``search_radius``·scale px (≤ ``max_hamming``, unique per keypoint); widen the radius
   once, then fall back to descriptor matching against the reference keyframe with
   PnP-RANSAC when the prediction finds too few.
3. Pose-only optimisation: Levenberg–Marquardt with χ²-gated inliers (4 rounds).
4. Lost when fewer than ``min_inliers`` remain — reported, never hidden.
5. A keyframe when the inliers fall under ``keyframe_ratio`` of the reference keyframe's,
   or every ``max_keyframe_gap`` frames; it adds the unmatched stereo points to the map.
"""

from dataclasses import dataclass
from enum import Enum

import cv2
import numpy as np
from scipy.spatial import cKDTree

from aeroinspect.features import descriptor_matches, row_distances
from aeroinspect.slam.ba import local_bundle_adjustment
from aeroinspect.slam.frame import StereoCamera, StereoFrame
from aeroinspect.slam.geometry import from_rvec, invert, project, refine_pose
from aeroinspect.slam.map import KeyFrame, Map


class State(Enum):
    INITIALISING = "initialising"
    TRACKING = "tracking"
    LOST = "lost"


@dataclass(frozen=True)
class TrackerConfig:
    """Tracking settings. ``max_depth_baselines``: stereo points farther than this many
    baselines are not used (ORB-SLAM's 40 leaves too few points for a 5 cm baseline in a
    room a few metres wide; at 80 the depth of a 0.2 px-accurate match is still within
    ~5 % at the limit). ``culling``: ORB-SLAM's map-point and keyframe culling
    (:meth:`Map.cull_points`, :meth:`Map.cull_keyframes`); off by default because on our
    test sequences it cost accuracy and time (see the README's results)."""

    min_init_points: int = 100
    min_inliers: int = 15
    search_radius: float = 7.0
    max_hamming: int = 100
    local_window: int = 5
    max_depth_baselines: float = 80.0
    local_ba: bool = True
    ba_iterations: int = 10
    keyframe_ratio: float = 0.75
    max_keyframe_gap: int = 20
    culling: bool = False
    min_found_ratio: float = 0.25
    keyframe_redundancy: float = 0.9


@dataclass(frozen=True)
class TrackResult:
    state: State
    T_wc: np.ndarray | None
    matches: int
    inliers: int
    keyframe: bool


class StereoTracker:
    def __init__(self, camera: StereoCamera, config: TrackerConfig = TrackerConfig()) -> None:
        self.camera, self.config = camera, config
        self.K = camera.K
        self.map = Map()
        self.state = State.INITIALISING
        self._T_cw: np.ndarray | None = None
        self._velocity = np.eye(4)
        self._ref_inliers = 0

    def track(self, frame: StereoFrame) -> TrackResult:
        if self.state is State.LOST:
            return TrackResult(State.LOST, None, 0, 0, False)
        if self.state is State.INITIALISING:
            return self._initialise(frame)
        predicted = self._velocity @ self._T_cw
        ids, kp, in_view = self._search(frame, predicted, self.config.search_radius)
        if len(ids) < 2 * self.config.min_inliers:
            ids, kp, in_view = self._search(frame, predicted, 2 * self.config.search_radius)
        self.map.visible[in_view] += 1
        T_cw, inlier = self._pose(frame, predicted, ids, kp)
        if inlier.sum() < self.config.min_inliers:
            ids, kp, T_cw, inlier = self._relocalise_on_reference(frame)
        n_in = int(inlier.sum())
        if n_in < self.config.min_inliers:
            self.state = State.LOST
            return TrackResult(State.LOST, None, len(ids), n_in, False)
        self.map.found[ids[inlier]] += 1
        self._velocity = T_cw @ invert(self._T_cw)
        self._T_cw = T_cw
        keyframe = (
            n_in < self.config.keyframe_ratio * self._ref_inliers
            or frame.index - self.map.keyframes[-1].frame >= self.config.max_keyframe_gap
        )
        if keyframe:
            self._insert_keyframe(frame, ids[inlier], kp[inlier])
        return TrackResult(State.TRACKING, invert(T_cw), len(ids), n_in, keyframe)

    def _initialise(self, frame: StereoFrame) -> TrackResult:
        if frame.has_depth.sum() < self.config.min_init_points:
            return TrackResult(State.INITIALISING, None, 0, 0, False)
        self._T_cw = np.eye(4)
        self._insert_keyframe(frame, np.zeros(0, np.int64), np.zeros(0, np.int64))
        self.state = State.TRACKING
        n = int(frame.has_depth.sum())
        return TrackResult(State.TRACKING, np.eye(4), n, n, True)

    fixed_keyframes = 1  # stereo: the oldest keyframe of the window fixes the gauge
    min_observers = 2  # keyframes; ORB-SLAM counts a stereo observation twice and asks > 3

    def _keyframe(self, frame: StereoFrame, kp: np.ndarray, ids: np.ndarray) -> KeyFrame:
        """A keyframe at the current pose whose keypoints ``kp`` observe map points ``ids``
        (``u_right`` is NaN for keypoints without stereo depth)."""
        point_ids = np.full(len(frame.features), -1, np.int64)
        point_ids[kp] = ids
        feats = frame.features
        with np.errstate(divide="ignore", invalid="ignore"):
            u_right = feats.xy[:, 0] - self.camera.fx * self.camera.baseline / frame.points_c[:, 2]
        self.map.next_keyframe_id += 1
        return KeyFrame(
            self.map.next_keyframe_id - 1,
            frame.index,
            frame.timestamp,
            invert(self._T_cw),
            point_ids,
            feats.xy.astype(np.float64),
            feats.scale.astype(np.float64),
            u_right,
            feats.descriptors,
        )

    def _insert_keyframe(self, frame: StereoFrame, ids: np.ndarray, kp: np.ndarray) -> None:
        kf = self._keyframe(frame, kp, ids)
        self._new_points(frame, kf)
        self.map.keyframes.append(kf)
        self._ref_inliers = int((kf.point_ids >= 0).sum())
        if self.config.culling:
            self.map.cull_points(kf.id, self.min_observers, self.config.min_found_ratio)
            self.map.cull_keyframes(
                self.config.local_window, self.fixed_keyframes, self.config.keyframe_redundancy
            )
        if self.config.local_ba:
            local_bundle_adjustment(
                self.map,
                self.camera,
                self.config.local_window,
                self.config.ba_iterations,
                self.fixed_keyframes,
            )
            self._T_cw = invert(self.map.keyframes[-1].T_wc)

    def _new_points(self, frame: StereoFrame, kf: KeyFrame) -> None:
        """Stereo: every keypoint with depth that no map point claims becomes a point."""
        new = frame.has_depth & (kf.point_ids < 0)
        world = frame.points_c[new] @ kf.T_wc[:3, :3].T + kf.T_wc[:3, 3]
        kf.point_ids[new] = self.map.add_points(world, frame.features.descriptors[new], kf.id)

    def _search(self, frame: StereoFrame, T_cw: np.ndarray, radius: float):
        """Map point ids and the keypoint index each matched, by projection; and the ids
        of every local point predicted in view."""
        ids = self.map.local_points(self.config.local_window)
        uv, z = project(T_cw, self.map.positions[ids], self.K)
        cam = self.camera
        ok = (
            (z > 0)
            & (uv[:, 0] >= 0)
            & (uv[:, 0] < cam.width)
            & (uv[:, 1] >= 0)
            & (uv[:, 1] < cam.height)
        )
        ids, uv = ids[ok], uv[ok]
        feats = frame.features
        none = np.zeros(0, np.int64)
        if len(ids) == 0 or len(feats) == 0:
            return none, none, ids
        tree = cKDTree(feats.xy)
        neighbours = tree.query_ball_point(uv, r=radius * float(feats.scale.max()))
        pi = np.repeat(np.arange(len(ids)), [len(n) for n in neighbours])
        ki = np.fromiter((k for n in neighbours for k in n), np.int64, len(pi))
        if len(pi) == 0:
            return none, none, ids
        near = np.linalg.norm(feats.xy[ki] - uv[pi], axis=1) <= radius * feats.scale[ki]
        pi, ki = pi[near], ki[near]
        dist = row_distances(self.map.descriptors[ids[pi]], feats.descriptors[ki])
        good = dist <= self.config.max_hamming
        pi, ki, dist = pi[good], ki[good], dist[good]
        order = np.lexsort((dist, pi))  # best candidate per point first
        first = np.ones(len(order), bool)
        first[1:] = pi[order][1:] != pi[order][:-1]
        pi, ki, dist = pi[order][first], ki[order][first], dist[order][first]
        order = np.lexsort((dist, ki))  # then one point per keypoint
        first = np.ones(len(order), bool)
        first[1:] = ki[order][1:] != ki[order][:-1]
        return ids[pi[order][first]], ki[order][first], ids

    def _pose(self, frame: StereoFrame, T_cw: np.ndarray, ids: np.ndarray, kp: np.ndarray):
        if len(ids) < self.config.min_inliers:
            return T_cw, np.zeros(len(ids), bool)
        sigma = frame.features.scale[kp].astype(np.float64)
        return refine_pose(T_cw, self.map.positions[ids], frame.features.xy[kp], sigma, self.K)

    def _relocalise_on_reference(self, frame: StereoFrame):
        ref = self.map.keyframes[-1]
        have = np.flatnonzero(ref.point_ids >= 0)
        ids_ref = ref.point_ids[have]
        pairs, _ = descriptor_matches(
            self.map.descriptors[ids_ref],
            frame.features.descriptors,
            ratio=0.8,
            max_distance=self.config.max_hamming,
        )
        empty = (np.zeros(0, np.int64),) * 2
        if len(pairs) < self.config.min_inliers:
            return *empty, self._T_cw, np.zeros(0, bool)
        ids, kp = ids_ref[pairs[:, 0]], pairs[:, 1]
        ok, rvec, tvec, _ = cv2.solvePnPRansac(
            self.map.positions[ids],
            frame.features.xy[kp].astype(np.float64),
            self.K,
            None,
            reprojectionError=3.0,
            iterationsCount=200,
            flags=cv2.SOLVEPNP_EPNP,
        )
        if not ok:
            return ids, kp, self._T_cw, np.zeros(len(ids), bool)
        T_cw, inlier = self._pose(frame, from_rvec(rvec, tvec), ids, kp)
        return ids, kp, T_cw, inlier
