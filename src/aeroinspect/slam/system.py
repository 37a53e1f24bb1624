"""The odometry a caller drives frame by frame (:class:`VisualOdometry`), and the loop that
runs it over a dataset: trajectory, per-frame statistics, loss reporting."""

import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

import cv2
import numpy as np

from aeroinspect.camera import CameraRig
from aeroinspect.datasets.base import Frame, Sequence
from aeroinspect.enhance import to_grey
from aeroinspect.errors import InputError
from aeroinspect.features import FRONTENDS, ORBConfig, make_runner
from aeroinspect.features.frame import StereoFrame
from aeroinspect.features.pair import RightImageWorker, RunnerSpec
from aeroinspect.slam.frame import StereoCamera, make_stereo_frame
from aeroinspect.slam.geometry import invert
from aeroinspect.slam.mono import MonoTracker, make_mono_frame
from aeroinspect.slam.tracking import State, StereoTracker, TrackerConfig
from aeroinspect.trajectory import Trajectory


@dataclass
class Prepared:
    """A frame made ready for tracking by :meth:`VisualOdometry.prepare`: its tracking
    frame (features, stereo depth), the grey image they came from, counts and stage times."""

    frame: Frame
    tracking: StereoFrame
    image: np.ndarray
    counts: dict
    timings: dict


@dataclass
class Step:
    """What one frame gave: its stats ``row``, the tracking ``state``, the world pose
    ``T_wc`` (None unless tracked), poses given afterwards to earlier frames
    (``backfill``: monocular initialisation), the tracking frame (features, stereo depth),
    the grey image its features came from (rectified for stereo) and the pose's 6×6
    covariance (camera centre, world-frame rotation; m², rad²) from the pose optimisation;
    ``velocity``: the camera's linear and angular velocity in the world frame (6,; m/s and
    rad/s; None where the tracker has none). ``row["how"]`` names the tracking step that
    gave the pose, or why each step failed; ``row["quality"]`` is 0–100 (0 when not
    tracked)."""

    row: dict
    state: State
    T_wc: np.ndarray | None
    frame: StereoFrame
    image: np.ndarray
    backfill: list[tuple[int, np.ndarray]] = field(default_factory=list)
    covariance: np.ndarray | None = None
    velocity: np.ndarray | None = None


def _close_loops(tracker) -> None:
    """Stop a tracker's loop-closing thread, if it has one."""
    loops = getattr(tracker, "loops", None)
    if loops is not None:
        loops.close()


RESET_KEYFRAMES = 5  # ORB-SLAM resets a lost map this small rather than relocalise in it


class VisualOdometry:
    """Frame-by-frame odometry for a rig: rectify (stereo), extract with the named front
    end, track. After a loss every later frame tries relocalisation in the map. With
    ``reinit`` a map of at most ``RESET_KEYFRAMES`` keyframes, or one not relocalised in
    within the tracker's ``reloc_window`` seconds, is replaced by a new map whose world
    frame is placed at the last tracked pose (so that a stereo trajectory stays roughly
    continuous). :attr:`losses` lists the frames where tracking was lost;
    :attr:`resets` counts the new maps. ``seed`` seeds OpenCV's RANSAC; ``where`` names
    the source in error messages. ``threads``: 2 extracts a stereo pair's two images at
    the same time on two cores (with an ORB front end the right image in a second
    process, :class:`~aeroinspect.features.pair.RightImageWorker`; the learned network,
    which leaves the interpreter lock free, on a second thread with its own ONNX Runtime
    session), 1 one after the other; the poses are the same."""

    def __init__(
        self,
        rig: CameraRig,
        frontend: str = "orb",
        config: TrackerConfig = TrackerConfig(),
        orb: ORBConfig = ORBConfig(),
        mono: bool = False,
        reinit: bool = False,
        seed: int = 0,
        where: str = "camera",
        keypoint_model: Path | None = None,
        threads: int = 2,
    ) -> None:
        if frontend not in FRONTENDS:
            raise InputError(
                f"unknown front end {frontend!r}; choose one of {', '.join(FRONTENDS)}"
            )
        if not mono and not rig.stereo:
            raise InputError(f"{where}: not a stereo dataset (no right camera)")
        if keypoint_model is not None and FRONTENDS[frontend].detector != "learned":
            raise InputError(f"a keypoint model is for the learned front end, not {frontend}")
        cv2.setRNGSeed(seed)
        self.seed = seed
        if threads not in (1, 2):
            raise InputError(f"threads must be 1 or 2, got {threads}")
        pair_at_once = threads == 2 and not mono  # then each image gets one network thread
        network_threads = 1 if pair_at_once else 2
        self.runner = make_runner(FRONTENDS[frontend], orb, keypoint_model, network_threads)
        self.config, self.mono, self.reinit, self.where = config, mono, reinit, where
        cam = rig.left
        self.size = cam.size
        if mono:
            self.camera = StereoCamera(cam.fx, cam.fy, cam.cx, cam.cy, 0.0, *cam.size)
            self._K, self._D = cam.K, cam.D
        else:
            rect = rig.rectifier()
            P = rect.P_left
            self.camera = StereoCamera(P[0, 0], P[1, 1], P[0, 2], P[1, 2], rect.baseline, *cam.size)
            self._rectifier = rect
            self._rectify_right = partial(rect.rectify_one, side=1)  # its extraction's step
        self._pool = self._worker = self._right_runner = None
        if pair_at_once:
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="right-image")
            if FRONTENDS[frontend].detector == "learned":  # its own session, on the thread
                self._right_runner = make_runner(
                    FRONTENDS[frontend], orb, keypoint_model, network_threads
                )
            else:
                self._worker = RightImageWorker(
                    self.runner, RunnerSpec(FRONTENDS[frontend], orb), cam.size,
                    self._rectify_right,
                )  # fmt: skip
        self.tracker = self._new_tracker()
        self.losses: list[int] = []
        self._resets, self._lost_since = 0, 0.0
        self._anchor = self._last = np.eye(4)
        self.frontend = frontend
        self.localising = False  # a loaded map not yet localised in
        self._map_path: Path | None = None  # the map loaded, for messages
        # each tracked frame's pose relative to the newest keyframe then, in this map,
        # for the trajectory as the final map puts it (:meth:`corrected_poses`)
        self._relative: dict[int, tuple[int, np.ndarray]] = {}
        # the up direction in the world frame, summed over the tracked frames that came
        # with gravity (``Frame.down``): a saved map's, when none is given
        self._up = np.zeros(3)

    def load_map(self, path: Path) -> dict:
        """Localise in the map saved at ``path`` (:mod:`aeroinspect.slam.mapfile`), in its
        world frame (ORB-SLAM's localisation mode): each frame tries relocalisation in it
        until one succeeds (those frames are not losses); then tracking follows the map,
        its local map the keyframes around the reference keyframe, and adds nothing to
        it. The map must be of this camera and of descriptors of this front end's kind.
        Returns its manifest."""
        from aeroinspect.slam import mapfile

        if self.mono:
            raise InputError(f"{path}: localisation in a saved map needs a stereo camera")
        m, manifest = mapfile.load_map(path)
        binary = FRONTENDS[self.frontend].detector != "learned"
        mapfile.check_camera(manifest, self.camera, path, binary)
        tracker = self._new_tracker()
        tracker.map, tracker.state = m, State.LOST
        tracker.localisation_only = True
        tracker.up_w = None if manifest.get("up") is None else np.asarray(manifest["up"], float)
        self.tracker, self._anchor, self._last = tracker, np.eye(4), np.eye(4)
        self.localising = True
        self._map_path = path
        return manifest

    def save_map(
        self,
        path: Path,
        source: str = "",
        frame: np.ndarray | None = None,
        up: tuple[float, float, float] | None = None,
    ) -> dict:
        """Save the map (after the local BA in flight) to ``path`` in the world frame of
        the trajectory (:mod:`aeroinspect.slam.mapfile`), or with ``frame`` (4×4, the
        trajectory's world frame in another one: an asset's) in that frame, so that
        whoever localises in it has poses there; ``up``: that frame's up direction, where
        known (None: the mean of what the tracked frames' gravity said, where they had
        it). Returns its manifest."""
        import copy

        from aeroinspect.slam import mapfile

        if self.mono:
            raise InputError(f"{path}: saving a map needs stereo (a monocular map has no scale)")
        self.tracker.finish_mapping()
        m = self.tracker.map
        # after a reset, into the world frame; with ``frame``, on into that one
        A = self._anchor if frame is None else np.asarray(frame, float) @ self._anchor
        if not np.allclose(A, np.eye(4)):
            m = copy.deepcopy(m)
            R, t = A[:3, :3], A[:3, 3]
            m.positions = m.positions @ R.T + t
            for kf in m.keyframes:
                kf.T_wc = A @ kf.T_wc
            m.retired = [replace(r, T_wc=A @ r.T_wc) for r in m.retired]
        if up is None and np.linalg.norm(self._up) > 0:  # (summed in the world frame)
            R = np.eye(3) if frame is None else np.asarray(frame, float)[:3, :3]
            up = tuple(R @ self._up / np.linalg.norm(self._up))
        return mapfile.save_map(path, m, self.camera, self.frontend, source, up)

    def warm_up(self) -> None:
        """Compile and cache what the first frames would otherwise pay for (JIT kernels,
        the network's first run) on a generated scene through a throwaway tracker, as a
        drone's software does before the camera starts; the odometry's own state, and
        OpenCV's RANSAC seed, are as they were. The scene is a plane 16 px of disparity
        away that the camera passes sideways, 40 px a frame, seen through this rig's
        lenses (the rectified pair made raw), so that the frames initialise, track by the
        reference keyframe and by the motion model, and make a keyframe whose local BA
        runs. (Until session 28 two still frames were given unrectified: on a rig that
        needs rectification they never initialised, and the first tracked frames, a
        keyframe's BA and the motion model's search compiled their kernels mid-flight:
        84 ms over EuRoC's first 50 frames.)"""
        from aeroinspect.datasets.synthetic import inspection_scene

        w, h = self.size
        disparity, step, n = 16, 40, 6
        scene = inspection_scene(h, w + disparity + step * (n - 1), seed=0)
        saved = (self.tracker, list(self.losses), self._resets, self._lost_since,
                 self._anchor, self._last, self.localising)  # fmt: skip
        self.tracker, self.localising = self._new_tracker(), False
        try:
            for i in range(n):
                x = step * i  # contiguous, as a camera's frames are (the kernels' types)
                left = np.ascontiguousarray(scene[:, x : x + w])
                right = np.ascontiguousarray(scene[:, x + disparity : x + disparity + w])
                if not self.mono:
                    left = self._rectifier.unrectify_one(left, 0)
                    right = self._rectifier.unrectify_one(right, 1)
                self.process(Frame(i, 0.05 * i, left, None if self.mono else right))
            self.tracker.finish_mapping()
        finally:
            _close_loops(self.tracker)  # the throwaway tracker's loop thread
            (self.tracker, self.losses, self._resets, self._lost_since,
             self._anchor, self._last, self.localising) = saved  # fmt: skip
            cv2.setRNGSeed(self.seed)

    def close(self) -> None:
        """Stop the extraction thread and process, and the loop-closing thread (the VO
        can no longer process frames)."""
        _close_loops(self.tracker)
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None
        if self._worker is not None:
            self._worker.close()
            self._worker = None

    def __enter__(self) -> "VisualOdometry":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def to_tracking_pixels(self, xy: np.ndarray) -> np.ndarray:
        """Pixels ``(N, 2)`` of the camera's image → those of the image the features live in
        (rectified for stereo, undistorted for mono)."""
        if self.mono:
            pts = np.asarray(xy, np.float64).reshape(-1, 1, 2)
            return cv2.undistortPoints(pts, self._K, self._D, P=self._K).reshape(-1, 2)
        return self._rectifier.rectify_points(xy)

    def _new_tracker(self) -> StereoTracker:
        if self.mono:
            return MonoTracker(self.camera, self.config)
        return StereoTracker(self.camera, self.config)

    @property
    def resets(self) -> int:
        """New maps started after losses."""
        return self._resets

    @property
    def loops_closed(self) -> int:
        loops = getattr(self.tracker, "loops", None)
        return 0 if loops is None else len(loops.closures)

    @property
    def reset_counter(self) -> int:
        """The autopilot's reset counter: the pose jumps, at new maps and loop closures."""
        return self._resets + self.loops_closed

    def corrected_poses(self) -> dict[int, np.ndarray]:
        """Every frame tracked in the current map, as its final keyframes put it
        (ORB-SLAM's saved trajectory: each frame's pose relative to the newest keyframe
        when it was tracked, on that keyframe's pose now, after local BA and loop
        closures). Frames of earlier maps (``reinit``) and of culled keyframes are
        left out (monocular: the frames before initialisation too). Monocular relative
        translations are scaled with their keyframe by Sim(3) closures
        (:attr:`StereoTracker.keyframe_scale`)."""
        m = self.tracker.map
        poses = {r.id: r.T_wc for r in m.retired} | {k.id: k.T_wc for k in m.keyframes}
        scales = self.tracker.keyframe_scale
        out = {}
        for i, (gen, kf, T) in self._relative.items():
            if gen == self._resets and kf in poses:
                if kf in scales:
                    T = T.copy()
                    T[:3, 3] *= scales[kf]
                out[i] = self._anchor @ poses[kf] @ T
        return out

    def _prepare(self, frame: Frame) -> tuple[StereoFrame, np.ndarray, dict, dict]:
        grey = to_grey(frame.image)
        t0 = time.perf_counter()
        if self.mono:
            mf = make_mono_frame(self.runner, self._K, self._D, grey, frame.index, frame.timestamp)
            return mf, grey, {}, {"ms_features": 1e3 * (time.perf_counter() - t0)}
        if frame.right is None:
            raise InputError(f"{self.where}: frame {frame.index} has no right image")
        rectified: list[tuple[np.ndarray, float]] = []

        def rectify_left(image: np.ndarray) -> np.ndarray:  # once the right's job started
            t = time.perf_counter()
            out = self._rectifier.rectify_one(image, 0)
            rectified.append((out, time.perf_counter() - t))
            return out

        sf = make_stereo_frame(
            self.runner, self.camera, grey, to_grey(frame.right), frame.index, frame.timestamp,
            self.config.max_depth_baselines, self._pool, self._rectify_right, rectify_left,
            self._worker, self._right_runner, waits := {},
        )  # fmt: skip
        (left, rect_s), total = rectified[0], time.perf_counter() - t0
        # the right image is rectified on the extraction thread: in ms_features
        timings = {"ms_rectify": 1e3 * rect_s, "ms_features": 1e3 * (total - rect_s), **waits}
        return sf, left, {"stereo": int(sf.has_depth.sum())}, timings

    def process(self, frame: Frame) -> Step:
        """Track one frame (its size must be the camera's): :meth:`prepare`, then
        :meth:`track`."""
        return self.track(self.prepare(frame))

    def prepare(self, frame: Frame) -> Prepared:
        """The first half of :meth:`process`: rectification, enhancement, features and
        stereo matching. It reads no tracking state, so it may run on another thread while
        :meth:`track` tracks the frame before (one ``prepare`` at a time)."""
        w, h = self.size
        if frame.image.shape[:2] != (h, w):
            raise InputError(
                f"{self.where}: frame {frame.index} is {frame.image.shape[1::-1]}"
                f", the camera is {w}×{h}"
            )
        return Prepared(frame, *self._prepare(frame))

    def track(self, prepared: Prepared) -> Step:
        """The second half of :meth:`process`: track a prepared frame (frames in order)."""
        frame, tf, image = prepared.frame, prepared.tracking, prepared.image
        counts, timings = prepared.counts, dict(prepared.timings)
        if self.localising:
            theirs, ours = self.tracker.map.descriptors.shape[-1], tf.features.descriptors.shape[-1]
            if len(tf.features) and ours != theirs:
                raise InputError(
                    f"{self._map_path}: the map's descriptors are {theirs} long, "
                    f"this front end's {ours}"
                )
        was_lost = self.tracker.state is State.LOST or self.localising
        self.tracker.down_c = frame.down
        mapper = getattr(self.tracker, "mapper", None)  # stereo: local BA on its thread
        waited = 0.0 if mapper is None else mapper.waited
        start = time.perf_counter()
        result = self.tracker.track(tf)
        timings["ms_tracking"] = 1e3 * (time.perf_counter() - start)
        waited = 0.0 if mapper is None else mapper.waited - waited
        backfill = [(i, self._anchor @ T) for i, T in getattr(result, "backfill", ())]
        row = {
            "frame": frame.index,
            "timestamp": frame.timestamp,
            "state": result.state.value,
            "map": self._resets,
            "features": len(tf.features),
            **counts,
            "matches": result.matches,
            "inliers": result.inliers,
            "keyframe": result.keyframe,
            "map_points": len(self.tracker.map),
            **timings,
            "ba_wait_ms": 1e3 * waited,  # of ms_tracking: waiting for a local BA result due
            "quality": result.quality,
            "how": result.how,
        }
        T_wc = None
        if result.state is State.LOST:
            if not was_lost:
                self.losses.append(frame.index)
                self._lost_since = frame.timestamp
            small = self.tracker.map.keyframes_made <= RESET_KEYFRAMES
            waited = frame.timestamp - self._lost_since >= self.config.reloc_window
            if self.reinit and (small or waited) and not self.localising:
                _close_loops(self.tracker)
                self.tracker, self._anchor = self._new_tracker(), self._last
                self._resets += 1
        elif result.T_wc is not None:
            T_wc = self._last = self._anchor @ result.T_wc
            self.localising = False
            if frame.down is not None:
                down = np.asarray(frame.down, float)
                self._up -= T_wc[:3, :3] @ (down / np.linalg.norm(down))
            if self.tracker.map.keyframes:
                newest = self.tracker.map.keyframes[-1]
                relative = invert(newest.T_wc) @ result.T_wc
                if newest.id in self.tracker.keyframe_scale:  # in the keyframe's first units
                    relative[:3, 3] /= self.tracker.keyframe_scale[newest.id]
                self._relative[frame.index] = (self._resets, newest.id, relative)
        cov, velocity = result.covariance, result.velocity
        if T_wc is not None:  # both into the anchored world frame
            A = np.kron(np.eye(2), self._anchor[:3, :3])
            cov = None if cov is None else A @ cov @ A.T
            velocity = None if velocity is None else A @ velocity
        return Step(row, result.state, T_wc, tf, image, backfill, cov, velocity)


@dataclass
class RunResult:
    """Poses of the tracked frames (in order, up to where tracking stopped), one stats row
    per processed frame, where tracking was first lost (None if never) and, with
    ``reinit``, every frame where it was lost and a new map was started;
    ``corrected``, the frames of the last map as its final keyframes put them
    (:meth:`VisualOdometry.corrected_poses`), and the loops closed (``closures``,
    :class:`~aeroinspect.slam.loop.Closure`)."""

    trajectory: Trajectory
    stats: list[dict] = field(default_factory=list)
    lost_at: int | None = None
    frames: int = 0
    losses: list[int] = field(default_factory=list)
    resets: int = 0
    seconds: float = 0.0
    corrected: Trajectory | None = None
    closures: list = field(default_factory=list)
    asset: dict | None = None  # with a fiducial: its sightings, and T_asset_world


def _track(
    sequence: Sequence,
    vo: VisualOdometry,
    progress: Callable[[dict], None] | None,
    warm_up: bool = False,
    on_step: Callable[[int, Step], None] | None = None,
) -> RunResult:
    """Run ``vo`` over the sequence (after :meth:`VisualOdometry.warm_up` with
    ``warm_up``); stop at a loss unless it re-initialises. Poses (including back-filled
    ones) are sorted into a trajectory; ``seconds`` times the frames only. ``on_step``
    sees each frame's index and step."""
    if warm_up:
        vo.warm_up()
    posed: dict[int, tuple[float, np.ndarray]] = {}
    stamps: dict[int, float] = {}
    stats: list[dict] = []
    began = time.perf_counter()
    for frame in sequence:
        stamps[frame.index] = frame.timestamp
        step = vo.process(frame)
        for index, T_wc in step.backfill:
            posed[index] = (stamps[index], T_wc)
        stats.append(step.row)
        if on_step is not None:
            on_step(frame.index, step)
        if progress is not None:
            progress(step.row)
        if step.state is State.LOST and not vo.reinit and not vo.localising:
            break
        if step.T_wc is not None:
            posed[frame.index] = (frame.timestamp, step.T_wc)
    seconds = time.perf_counter() - began
    traj = _trajectory({i: posed[i] for i in sorted(posed)})
    vo.tracker.finish_mapping()
    fixed = vo.corrected_poses()
    corrected = _trajectory({i: (stamps[i], fixed[i]) for i in sorted(fixed)})
    loops = vo.tracker.loops
    closures = [] if loops is None else list(loops.closures)
    first = vo.losses[0] if vo.losses else None
    return RunResult(
        traj, stats, first, len(stats), list(vo.losses), vo.resets, seconds, corrected, closures
    )


def _trajectory(posed: dict[int, tuple[float, np.ndarray]]) -> Trajectory:
    if not posed:
        return Trajectory(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 4)))
    stamps = np.array([t for t, _ in posed.values()])
    return Trajectory.from_matrices(stamps, np.array([T for _, T in posed.values()]))


def run_stereo(
    sequence: Sequence,
    frontend: str = "orb",
    config: TrackerConfig = TrackerConfig(),
    orb: ORBConfig = ORBConfig(),
    progress: Callable[[dict], None] | None = None,
    seed: int = 0,
    reinit: bool = False,
    keypoint_model: Path | None = None,
    warm_up: bool = False,
    load_map: Path | None = None,
    save_map: Path | None = None,
    fiducial=None,
) -> RunResult:
    """Track a stereo sequence with the named front end; stops at the first loss, or
    with ``reinit`` starts a new map and goes on. ``seed`` seeds OpenCV's RANSAC;
    ``keypoint_model``: the network of the ``learned`` front end (None: the shipped one).
    ``warm_up``: :meth:`VisualOdometry.warm_up` before the first frame, as onboard does
    (the same poses; the result's ``seconds``, the frames' time, then holds no JIT
    compilation or first inference). ``load_map``: start in a saved map, in its world
    frame (:meth:`VisualOdometry.load_map`); ``save_map``: save the map at the end.
    ``fiducial``: a :class:`~aeroinspect.slam.fiducial.Marker` whose sightings fix the
    asset frame: the trajectories and the saved map are given in it."""
    from aeroinspect.slam.fiducial import AssetFrame

    where = str(sequence.path)
    with VisualOdometry(
        sequence.rig, frontend, config, orb, False, reinit, seed, where, keypoint_model
    ) as vo:
        if load_map is not None:
            vo.load_map(load_map)
        asset = None if fiducial is None else AssetFrame(fiducial, vo.camera.K)
        seen = None if asset is None else lambda i, step: asset.add(i, step.T_wc, step.image)
        result = _track(sequence, vo, progress, warm_up, seen)
        T_aw = None if asset is None else asset.transform()
        if T_aw is not None:
            result.trajectory = _moved(result.trajectory, T_aw)
            result.corrected = _moved(result.corrected, T_aw)
            result.asset = asset.summary() | {"T_asset_world": T_aw.tolist()}
        if save_map is not None:
            vo.save_map(save_map, where, frame=T_aw)
        return result


def _moved(traj: Trajectory | None, T: np.ndarray) -> Trajectory | None:
    """``traj`` with every pose taken into another frame (``T`` from its own)."""
    if traj is None or not len(traj.timestamps):
        return traj
    return Trajectory.from_matrices(traj.timestamps, T @ traj.matrices())


def run_mono(
    sequence: Sequence,
    frontend: str = "orb",
    config: TrackerConfig = TrackerConfig(),
    orb: ORBConfig = ORBConfig(),
    progress: Callable[[dict], None] | None = None,
    seed: int = 0,
    reinit: bool = False,
    keypoint_model: Path | None = None,
    warm_up: bool = False,
) -> RunResult:
    """Track the left camera of a sequence monocularly (poses up to one global scale;
    each new map after a loss with ``reinit`` has a scale of its own). ``seed`` seeds
    OpenCV's RANSAC; ``keypoint_model`` and ``warm_up`` as for :func:`run_stereo`."""
    where = str(sequence.path)
    with VisualOdometry(
        sequence.rig, frontend, config, orb, True, reinit, seed, where, keypoint_model
    ) as vo:
        return _track(sequence, vo, progress, warm_up)
