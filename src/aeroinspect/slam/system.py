"""Running the tracker over a dataset: trajectory, per-frame statistics, loss reporting."""

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np

from aeroinspect.datasets.base import Sequence
from aeroinspect.enhance import to_grey
from aeroinspect.errors import InputError
from aeroinspect.features import FRONTENDS, FrontEndRunner, ORBConfig
from aeroinspect.slam.frame import StereoCamera, make_stereo_frame
from aeroinspect.slam.mono import MonoTracker, make_mono_frame
from aeroinspect.slam.tracking import State, StereoTracker, TrackerConfig
from aeroinspect.trajectory import Trajectory


@dataclass
class RunResult:
    """Poses of the tracked frames (in order, up to where tracking stopped), one stats row
    per processed frame, and where tracking was lost (None if never)."""

    trajectory: Trajectory
    stats: list[dict] = field(default_factory=list)
    lost_at: int | None = None
    frames: int = 0


def stereo_camera(sequence: Sequence) -> tuple[StereoCamera, Callable]:
    """The rectified camera of a stereo dataset and the function that rectifies a pair."""
    if not sequence.rig.stereo:
        raise InputError(f"{sequence.path}: not a stereo dataset (no right camera)")
    rect = sequence.rig.rectifier()
    P = rect.P_left
    w, h = sequence.rig.left.size
    camera = StereoCamera(P[0, 0], P[1, 1], P[0, 2], P[1, 2], rect.baseline, w, h)
    return camera, rect.rectify


def run_stereo(
    sequence: Sequence,
    frontend: str = "orb",
    config: TrackerConfig = TrackerConfig(),
    orb: ORBConfig = ORBConfig(),
    progress: Callable[[dict], None] | None = None,
    seed: int = 0,
) -> RunResult:
    """Track a stereo sequence with the named front end; stops at the first loss.
    ``seed`` seeds OpenCV's RANSAC."""
    cv2.setRNGSeed(seed)
    if frontend not in FRONTENDS:
        raise InputError(f"unknown front end {frontend!r}; choose one of {', '.join(FRONTENDS)}")
    camera, rectify = stereo_camera(sequence)
    runner = FrontEndRunner(FRONTENDS[frontend], orb)
    tracker = StereoTracker(camera, config)
    stamps, poses, stats = [], [], []
    lost_at = None
    for frame in sequence:
        if frame.right is None:
            raise InputError(f"{sequence.path}: frame {frame.index} has no right image")
        if frame.image.shape[:2] != (camera.height, camera.width):
            raise InputError(
                f"{sequence.path}: frame {frame.index} is {frame.image.shape[1::-1]}"
                f", the camera is {camera.width}×{camera.height}"
            )
        t0 = time.perf_counter()
        left, right = rectify(to_grey(frame.image), to_grey(frame.right))
        t1 = time.perf_counter()
        sf = make_stereo_frame(
            runner, camera, left, right, frame.index, frame.timestamp, config.max_depth_baselines
        )
        t2 = time.perf_counter()
        result = tracker.track(sf)
        t3 = time.perf_counter()
        row = {
            "frame": frame.index,
            "timestamp": frame.timestamp,
            "state": result.state.value,
            "features": len(sf.features),
            "stereo": int(sf.has_depth.sum()),
            "matches": result.matches,
            "inliers": result.inliers,
            "keyframe": result.keyframe,
            "map_points": len(tracker.map),
            "ms_rectify": 1e3 * (t1 - t0),
            "ms_features": 1e3 * (t2 - t1),
            "ms_tracking": 1e3 * (t3 - t2),
        }
        stats.append(row)
        if progress is not None:
            progress(row)
        if result.state is State.LOST:
            lost_at = frame.index
            break
        if result.T_wc is not None:
            stamps.append(frame.timestamp)
            poses.append(result.T_wc)
    if not poses:
        traj = Trajectory(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 4)))
    else:
        traj = Trajectory.from_matrices(np.array(stamps), np.array(poses))
    return RunResult(traj, stats, lost_at, len(stats))


def run_mono(
    sequence: Sequence,
    frontend: str = "orb",
    config: TrackerConfig = TrackerConfig(),
    orb: ORBConfig = ORBConfig(),
    progress: Callable[[dict], None] | None = None,
    seed: int = 0,
) -> RunResult:
    """Track the left camera of a sequence monocularly (poses up to one global scale).
    ``seed`` seeds OpenCV's RANSAC."""
    cv2.setRNGSeed(seed)
    if frontend not in FRONTENDS:
        raise InputError(f"unknown front end {frontend!r}; choose one of {', '.join(FRONTENDS)}")
    cam = sequence.rig.left
    w, h = cam.size
    camera = StereoCamera(cam.fx, cam.fy, cam.cx, cam.cy, 0.0, w, h)
    runner = FrontEndRunner(FRONTENDS[frontend], orb)
    tracker = MonoTracker(camera, config)
    posed: dict[int, tuple[float, np.ndarray]] = {}
    stamps = {}
    stats = []
    lost_at = None
    for frame in sequence:
        if frame.image.shape[:2] != (h, w):
            raise InputError(
                f"{sequence.path}: frame {frame.index} is {frame.image.shape[1::-1]}"
                f", the camera is {w}×{h}"
            )
        stamps[frame.index] = frame.timestamp
        t1 = time.perf_counter()
        mf = make_mono_frame(
            runner, cam.K, cam.D, to_grey(frame.image), frame.index, frame.timestamp
        )
        t2 = time.perf_counter()
        result = tracker.track(mf)
        t3 = time.perf_counter()
        for index, T_wc in getattr(result, "backfill", ()):
            posed[index] = (stamps[index], T_wc)
        row = {
            "frame": frame.index,
            "timestamp": frame.timestamp,
            "state": result.state.value,
            "features": len(mf.features),
            "matches": result.matches,
            "inliers": result.inliers,
            "keyframe": result.keyframe,
            "map_points": len(tracker.map),
            "ms_features": 1e3 * (t2 - t1),
            "ms_tracking": 1e3 * (t3 - t2),
        }
        stats.append(row)
        if progress is not None:
            progress(row)
        if result.state is State.LOST:
            lost_at = frame.index
            break
        if result.T_wc is not None:
            posed[frame.index] = (frame.timestamp, result.T_wc)
    order = sorted(posed)
    if not order:
        traj = Trajectory(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 4)))
    else:
        traj = Trajectory.from_matrices(
            np.array([posed[i][0] for i in order]), np.array([posed[i][1] for i in order])
        )
    return RunResult(traj, stats, lost_at, len(stats))
