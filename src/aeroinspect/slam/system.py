"""Running the tracker over a dataset: trajectory, per-frame statistics, loss reporting."""

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import cv2
import numpy as np

from aeroinspect.datasets.base import Frame, Sequence
from aeroinspect.enhance import to_grey
from aeroinspect.errors import InputError
from aeroinspect.features import FRONTENDS, FrontEndRunner, ORBConfig
from aeroinspect.slam.frame import StereoCamera, StereoFrame, make_stereo_frame
from aeroinspect.slam.mono import MonoTracker, make_mono_frame
from aeroinspect.slam.tracking import State, StereoTracker, TrackerConfig
from aeroinspect.trajectory import Trajectory


@dataclass
class RunResult:
    """Poses of the tracked frames (in order, up to where tracking stopped), one stats row
    per processed frame, where tracking was first lost (None if never) and, with
    ``reinit``, every frame where it was lost and a new map was started."""

    trajectory: Trajectory
    stats: list[dict] = field(default_factory=list)
    lost_at: int | None = None
    frames: int = 0
    losses: list[int] = field(default_factory=list)
    resets: int = 0
    seconds: float = 0.0


def stereo_camera(sequence: Sequence) -> tuple[StereoCamera, Callable]:
    """The rectified camera of a stereo dataset and the function that rectifies a pair."""
    if not sequence.rig.stereo:
        raise InputError(f"{sequence.path}: not a stereo dataset (no right camera)")
    rect = sequence.rig.rectifier()
    P = rect.P_left
    w, h = sequence.rig.left.size
    camera = StereoCamera(P[0, 0], P[1, 1], P[0, 2], P[1, 2], rect.baseline, w, h)
    return camera, rect.rectify


def _track(
    sequence: Sequence,
    make_tracker: Callable[[], StereoTracker],
    size: tuple[int, int],
    prepare: Callable[[Frame], tuple[StereoFrame, dict, dict]],
    progress: Callable[[dict], None] | None,
    reinit: bool = False,
) -> RunResult:
    """The loop both modes share: check each frame's size, prepare it (``prepare`` returns
    the tracking frame, extra counts and its stage timings), track, record a stats row;
    at a loss stop, or with ``reinit`` start a new map (its world frame placed at the last
    tracked pose, so that a stereo trajectory stays roughly continuous) and go on. Poses
    (including back-filled ones) are sorted into a trajectory."""
    w, h = size
    posed: dict[int, tuple[float, np.ndarray]] = {}
    stamps: dict[int, float] = {}
    stats: list[dict] = []
    losses: list[int] = []
    tracker, anchor, last_pose = make_tracker(), np.eye(4), np.eye(4)
    began = time.perf_counter()
    for frame in sequence:
        if frame.image.shape[:2] != (h, w):
            raise InputError(
                f"{sequence.path}: frame {frame.index} is {frame.image.shape[1::-1]}"
                f", the camera is {w}×{h}"
            )
        stamps[frame.index] = frame.timestamp
        tf, counts, timings = prepare(frame)
        start = time.perf_counter()
        result = tracker.track(tf)
        timings["ms_tracking"] = 1e3 * (time.perf_counter() - start)
        for index, T_wc in getattr(result, "backfill", ()):
            posed[index] = (stamps[index], anchor @ T_wc)
        row = {
            "frame": frame.index,
            "timestamp": frame.timestamp,
            "state": result.state.value,
            "map": len(losses),
            "features": len(tf.features),
            **counts,
            "matches": result.matches,
            "inliers": result.inliers,
            "keyframe": result.keyframe,
            "map_points": len(tracker.map),
            **timings,
        }
        stats.append(row)
        if progress is not None:
            progress(row)
        if result.state is State.LOST:
            losses.append(frame.index)
            if not reinit:
                break
            tracker, anchor = make_tracker(), last_pose
            continue
        if result.T_wc is not None:
            last_pose = anchor @ result.T_wc
            posed[frame.index] = (frame.timestamp, last_pose)
    order = sorted(posed)
    if not order:
        traj = Trajectory(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 4)))
    else:
        traj = Trajectory.from_matrices(
            np.array([posed[i][0] for i in order]), np.array([posed[i][1] for i in order])
        )
    first = losses[0] if losses else None
    resets = len(losses) if reinit else 0
    seconds = time.perf_counter() - began
    return RunResult(traj, stats, first, len(stats), losses, resets, seconds)


def _runner(frontend: str, orb: ORBConfig, seed: int) -> FrontEndRunner:
    cv2.setRNGSeed(seed)
    if frontend not in FRONTENDS:
        raise InputError(f"unknown front end {frontend!r}; choose one of {', '.join(FRONTENDS)}")
    return FrontEndRunner(FRONTENDS[frontend], orb)


def run_stereo(
    sequence: Sequence,
    frontend: str = "orb",
    config: TrackerConfig = TrackerConfig(),
    orb: ORBConfig = ORBConfig(),
    progress: Callable[[dict], None] | None = None,
    seed: int = 0,
    reinit: bool = False,
) -> RunResult:
    """Track a stereo sequence with the named front end; stops at the first loss, or
    with ``reinit`` starts a new map and goes on. ``seed`` seeds OpenCV's RANSAC."""
    runner = _runner(frontend, orb, seed)
    camera, rectify = stereo_camera(sequence)

    def prepare(frame: Frame) -> tuple[StereoFrame, dict, dict]:
        if frame.right is None:
            raise InputError(f"{sequence.path}: frame {frame.index} has no right image")
        t0 = time.perf_counter()
        left, right = rectify(to_grey(frame.image), to_grey(frame.right))
        t1 = time.perf_counter()
        sf = make_stereo_frame(
            runner, camera, left, right, frame.index, frame.timestamp, config.max_depth_baselines
        )
        t2 = time.perf_counter()
        timings = {"ms_rectify": 1e3 * (t1 - t0), "ms_features": 1e3 * (t2 - t1)}
        return sf, {"stereo": int(sf.has_depth.sum())}, timings

    return _track(
        sequence,
        lambda: StereoTracker(camera, config),
        (camera.width, camera.height),
        prepare,
        progress,
        reinit,
    )


def run_mono(
    sequence: Sequence,
    frontend: str = "orb",
    config: TrackerConfig = TrackerConfig(),
    orb: ORBConfig = ORBConfig(),
    progress: Callable[[dict], None] | None = None,
    seed: int = 0,
    reinit: bool = False,
) -> RunResult:
    """Track the left camera of a sequence monocularly (poses up to one global scale;
    each new map after a loss with ``reinit`` has a scale of its own). ``seed`` seeds
    OpenCV's RANSAC."""
    runner = _runner(frontend, orb, seed)
    cam = sequence.rig.left
    w, h = cam.size

    def prepare(frame: Frame) -> tuple[StereoFrame, dict, dict]:
        t0 = time.perf_counter()
        mf = make_mono_frame(
            runner, cam.K, cam.D, to_grey(frame.image), frame.index, frame.timestamp
        )
        return mf, {}, {"ms_features": 1e3 * (time.perf_counter() - t0)}

    camera = StereoCamera(cam.fx, cam.fy, cam.cx, cam.cy, 0.0, w, h)
    return _track(sequence, lambda: MonoTracker(camera, config), (w, h), prepare, progress, reinit)
