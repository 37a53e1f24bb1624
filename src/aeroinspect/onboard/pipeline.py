"""The onboard pipeline: capture → features → tracking → pose to the autopilot, and
tracking → detection, each stage in its own thread. Capture hands frames to the odometry
through a drop-oldest queue, so an odometry that falls behind loses frames (counted)
instead of building latency. The odometry is two stages, as VINS-Fusion's feature tracker
and estimator are: the features of frame k+1 (rectification, enhancement, extraction,
stereo matching: :meth:`VisualOdometry.prepare`) are made while frame k is tracked
(:meth:`VisualOdometry.track`), handed over one at a time; so the odometry keeps up
with frames as often as its longer half takes, not the sum of both (``pipelined``).

Latency is measured on the monotonic clock from the moment a frame was captured to the
moment its pose was handed to the links (end to end), with the queue wait and the
odometry time (enhancement, features, tracking) beside it.
"""

import logging
import os
import queue
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from aeroinspect.datasets.base import Frame
from aeroinspect.datasets.synthetic import inspection_scene
from aeroinspect.detect.deploy import OnnxDetector
from aeroinspect.detect.localise import Placed, place
from aeroinspect.detect.worker import DetectorProcess
from aeroinspect.enhance import enhance
from aeroinspect.errors import AeroinspectError, ConfigError
from aeroinspect.features import FRONTENDS
from aeroinspect.link import MavlinkLink, UdpTextLink
from aeroinspect.onboard.queues import DropOldest
from aeroinspect.onboard.recorder import Recorder
from aeroinspect.onboard.rows import PoseTrack, RowLog
from aeroinspect.onboard.sources import Captured
from aeroinspect.slam.system import Prepared, Step, VisualOdometry
from aeroinspect.slam.tracking import State, TrackerConfig
from aeroinspect.trajectory import Trajectory

log = logging.getLogger(__name__)


def _nicer(increment: int) -> None:
    """Lower the calling thread's CPU priority by ``increment`` (its own nice value on
    Linux; elsewhere it would be the whole process's, so nothing is done there)."""
    if increment <= 0 or not sys.platform.startswith("linux"):
        return
    tid = threading.get_native_id()
    try:
        os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + increment)
    except OSError as exc:  # a sandbox that forbids it: the run goes on at equal priority
        log.warning("could not lower the detector thread's priority: %s", exc)


@dataclass(frozen=True)
class _Ready:
    """A captured frame prepared for tracking, with when its preparation started and ended
    (monotonic clock)."""

    cap: Captured
    prepared: Prepared
    t_start: float
    t_ready: float


MAP_KEYFRAMES = 200  # ~18 MB of map; round the rendered room ~45 s of flight (a keyframe
# every ~4.5 frames at 20 Hz), far more than local BA's 10 and a relocalisation's reach


@dataclass(frozen=True)
class OnboardConfig:
    """``reinit``: start a new map after a loss (the MAVLink reset counter goes up).
    ``scale``: metres per map unit for a monocular run (required to send poses).
    ``max_age``: a pose older than this (s, capture to send) is not sent (stale).
    ``detect_enhance``: the detector sees the frame enhanced by the front end's enhancer
    (as the simulated inspection does); off: the raw frame. ``keypoint_model``: the
    network of the ``learned`` front end (None: the shipped one). ``detect_nice``: the
    detector's thread runs this much nicer than the rest (Linux gives each thread its own
    nice value), so that where the two contend for a core the odometry's threads — the
    tracking, the right image's extraction, local BA, whose result is due a frame later —
    get it and the detector takes what is left (0: the same priority). ``detect_process``:
    enhancement and detection in a worker process (:mod:`aeroinspect.detect.worker`) at
    ``detect_nice``, so that they never hold the odometry's interpreter lock; off: in the
    detector's thread. ``pipelined``: features and tracking in two threads (off: one after
    the other in one). ``stall_after``: a camera that gives no frame for this long (s) is
    reported stalled — an event in the log, the summary and the recording — and again
    when it resumes (poses older than ``max_age`` are never sent, so none goes out from
    before the stall). ``tracker``: the odometry's settings; by default its map is
    bounded to the newest ``MAP_KEYFRAMES`` keyframes (:attr:`TrackerConfig.max_keyframes`),
    so that a flight of hours holds its memory. ``load_map``: localise in a map saved
    before (:meth:`VisualOdometry.load_map`: poses in its world frame, none sent until
    the first relocalisation is confirmed); ``save_map``: write the map there when the
    run ends without an error (:meth:`VisualOdometry.save_map`; stereo only; its up
    direction from the autopilot's attitude where it was heard). ``gravity_age``: with a
    MAVLink link, each frame carries where gravity points in the camera by the
    autopilot's newest attitude (:meth:`MavlinkLink.gravity`) if it came within this
    many seconds, so that relocalisation refuses poses rolled or pitched against it
    (:attr:`TrackerConfig.reloc_gravity_deg`)."""

    frontend: str = "afe"
    mono: bool = False
    reinit: bool = True
    scale: float | None = None
    detect_rate: float = 5.0
    queue: int = 1
    duration: float | None = None
    max_age: float = 0.5
    detect_enhance: bool = True
    seed: int = 0
    tracker: TrackerConfig = field(
        default_factory=lambda: TrackerConfig(max_keyframes=MAP_KEYFRAMES)
    )
    keypoint_model: Path | None = None
    detect_nice: int = 10
    detect_process: bool = True
    pipelined: bool = True
    stall_after: float = 0.5
    load_map: Path | None = None
    save_map: Path | None = None
    gravity_age: float = 0.2


def _percentiles(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"median": None, "p95": None, "max": None}
    a = np.asarray(values)
    return {
        "median": float(np.median(a)),
        "p95": float(np.percentile(a, 95)),
        "max": float(a.max()),
    }


@dataclass
class Counters:
    frames_in: int = 0
    with_gravity: int = 0  # frames given the autopilot's gravity
    processed: int = 0
    tracked: int = 0
    sent: int = 0
    stale: int = 0
    detector_runs: int = 0
    detections: int = 0
    e2e_ms: list[float] = field(default_factory=list)
    wait_ms: list[float] = field(default_factory=list)
    vo_ms: list[float] = field(default_factory=list)
    detect_ms: list[float] = field(default_factory=list)


class Onboard:
    """Runs a source (:mod:`aeroinspect.onboard.sources`) through the odometry, the links
    and the detector until the source ends, ``stop`` is set or ``duration`` passes."""

    def __init__(
        self,
        source,
        config: OnboardConfig = OnboardConfig(),
        mavlink: MavlinkLink | None = None,
        udp: UdpTextLink | None = None,
        detector: OnnxDetector | None = None,
        recorder: Recorder | None = None,
        sinks: tuple = (),
    ) -> None:
        if config.mono and (mavlink or udp or sinks) and config.scale is None:
            raise ConfigError(
                "a monocular run knows poses only up to scale: give --scale (metres per "
                "map unit) to send them to the autopilot, or use a stereo camera"
            )
        self.source, self.config = source, config
        self.mavlink, self.udp, self.detector, self.recorder = mavlink, udp, detector, recorder
        # more outputs (a ROS node's publishers): ``send_pose(stamp, T, step, resets, scale)``
        # with each pose sent (metric ``T``), ``detections(cap, step, records)`` with each
        # detector run's detections
        self.sinks = tuple(sinks)
        self.vo = VisualOdometry(source.rig, config.frontend, config.tracker,
                                 mono=config.mono, reinit=config.reinit, seed=config.seed,
                                 where=source.name,
                                 keypoint_model=config.keypoint_model)  # fmt: skip
        try:
            if config.mono and (config.load_map or config.save_map):
                raise ConfigError(
                    "saving or loading a map needs stereo (a monocular map has no scale)"
                )
            if config.load_map is not None:
                self.vo.load_map(config.load_map)
        except BaseException:  # a map it cannot use: the odometry's workers end here
            self.vo.close()
            raise
        self.counters = Counters()
        self.stats = RowLog()  # a row a processed frame, in columns (a flight of hours)
        self.poses = PoseTrack()
        self.error: str | None = None
        self.state = "starting"
        self._dropped_frames: list[int] = []  # the indices, in the order they were dropped
        self._vo_queue: DropOldest[Captured] = DropOldest(
            config.queue, lambda cap: self._dropped_frames.append(cap.frame.index)
        )
        self._det_queue: DropOldest[tuple[Captured, Step]] = DropOldest(1)
        self._ready: queue.Queue[_Ready | None] = queue.Queue(maxsize=1)  # features → tracking
        self._tracking_done = threading.Event()
        self._abandoned = 0  # prepared frames the tracking stage never took (it failed)
        self._stop = threading.Event()
        self._detector_process: DetectorProcess | None = None
        self.detector_error: str | None = None
        self.events: list[dict[str, object]] = []  # what went wrong and came right, in order
        self._events_lock = threading.Lock()
        self._corrupt_frames: list[int] = []
        self._began = time.monotonic()
        self._last_frame_at: float | None = None  # the watchdog's clock (None: not started)
        self._stalled = False
        self._last_index: int | None = None

    # -- stages ---------------------------------------------------------------------------

    def _fail(self, exc: Exception) -> None:
        self.error = str(exc)
        log.error("%s", exc)
        self._stop.set()

    def _event(self, kind: str, detail: str) -> None:
        """Something the operator should know of, that the run survives: logged, and kept
        for the summary (and so the recording)."""
        with self._events_lock:
            at = time.monotonic() - self._began
            self.events.append({"t": round(at, 3), "kind": kind, "detail": detail})
        log.warning("%s: %s", kind, detail)

    def _frame_problem(self, frame: Frame) -> str | None:
        """Why a frame cannot be used (None: it can): an image of another size or kind than
        the camera's, or a stereo frame without its right image."""
        w, h = self.source.rig.left.size
        images = [("image", frame.image)]
        if not self.config.mono:
            images.append(("right image", frame.right))
        for name, image in images:
            if not isinstance(image, np.ndarray):
                return f"no {name}"
            if (
                image.dtype != np.uint8
                or image.ndim not in (2, 3)
                or (image.ndim == 3 and image.shape[2] != 3)
            ):
                return f"{name} {image.dtype} {image.shape}: not 8-bit grey or BGR"
            if image.shape[:2] != (h, w):
                return f"{name} {image.shape[1]}x{image.shape[0]}, the camera's is {w}x{h}"
        return None

    def _watch(self) -> None:
        """The camera watchdog, on run()'s loop: an event when no frame came for
        ``stall_after`` seconds (the capture stage reports the resumption)."""
        last = self._last_frame_at
        if last is None or self._stalled:
            return
        quiet = time.monotonic() - last
        if quiet >= self.config.stall_after:
            self._stalled = True
            last_index = self._last_index
            after = "before the first frame" if last_index is None else f"after frame {last_index}"
            self._event("camera stalled", f"no frame for {quiet:.2f} s {after}")

    def _capture(self) -> None:
        began = time.monotonic()
        self._last_frame_at = began
        try:
            for cap in self.source.frames(self._stop):
                now = time.monotonic()
                if self._stalled:
                    self._stalled = False
                    self._event("camera resumed", f"frame {cap.frame.index} after "
                                f"{now - self._last_frame_at:.2f} s without one")  # fmt: skip
                self._last_frame_at, self._last_index = now, cap.frame.index
                problem = self._frame_problem(cap.frame)
                if problem is not None:
                    self._corrupt_frames.append(cap.frame.index)
                    self._event("corrupt frame", f"frame {cap.frame.index}: {problem}; skipped")
                    continue
                self.counters.frames_in += 1
                if self.mavlink is not None:
                    down = self.mavlink.gravity(self.config.gravity_age)
                    if down is not None:
                        cap = replace(cap, frame=replace(cap.frame, down=down))
                        self.counters.with_gravity += 1
                if self.recorder is not None:
                    self.recorder.add_frame(cap.frame)
                self._vo_queue.put(cap)
                if self.config.duration and time.monotonic() - began >= self.config.duration:
                    break
        except AeroinspectError as exc:
            self._fail(exc)
        finally:
            self._last_frame_at = None  # the source has ended: nothing left to watch
            self._vo_queue.close(drain=True)

    def _send(self, cap: Captured, step: Step) -> bool:
        if step.T_wc is None or not (self.mavlink or self.udp or self.sinks):
            return False
        if time.monotonic() - cap.t_capture > self.config.max_age:
            self.counters.stale += 1
            return False
        scale = self.config.scale or 1.0
        T = step.T_wc.copy()
        T[:3, 3] *= scale
        if self.mavlink is not None:
            usec = round(cap.frame.timestamp * 1e6)
            self.mavlink.send_pose(
                usec,
                T,
                step.covariance,
                self.vo.reset_counter,
                scale,
                step.velocity,
                step.row["quality"],
            )
        if self.udp is not None:
            self.udp.send_pose(T)
        for sink in self.sinks:
            sink.send_pose(cap.frame.timestamp, T, step, self.vo.resets, scale)
        return True

    def _odometry_failed(self, exc: Exception) -> None:
        """End the run on an error in either odometry stage (called in its handler): a
        clear input or configuration error as it is, a bug loudly, with its traceback
        logged — never fly on without odometry."""
        if isinstance(exc, AeroinspectError):
            self._fail(exc)
            return
        log.exception("the odometry stage failed")
        self._fail(RuntimeError(f"the odometry stage failed: {type(exc).__name__}: {exc}"))

    def _features(self) -> None:
        """The odometry's first half (pipelined): frames from capture, prepared, handed to
        the tracking stage one at a time (it waits for the tracking to take each)."""
        try:
            while (cap := self._vo_queue.get()) is not None:
                if not self._hand_over(self._prepare(cap)):
                    break
        except Exception as exc:
            self._odometry_failed(exc)
        finally:
            self._hand_over(None)

    def _hand_over(self, ready: "_Ready | None") -> bool:
        """Put ``ready`` (None: the end) for the tracking stage; False, and counted as
        abandoned, once that stage has ended (it failed) and will never take it."""
        while not self._tracking_done.is_set():
            try:
                self._ready.put(ready, timeout=0.05)
                return True
            except queue.Full:
                continue
        if ready is not None:
            self._abandoned += 1
            self._dropped_frames.append(ready.cap.frame.index)
        return False

    def _next(self) -> "_Ready | None":
        """The next prepared frame: from the features stage, or prepared here (serial)."""
        if self.config.pipelined:
            return self._ready.get()
        cap = self._vo_queue.get()
        return None if cap is None else self._prepare(cap)

    def _prepare(self, cap: Captured) -> _Ready:
        t0 = time.monotonic()
        return _Ready(cap, self.vo.prepare(cap.frame), t0, time.monotonic())

    def _odometry(self) -> None:
        c, period = self.counters, 1.0 / self.config.detect_rate
        next_detect = -np.inf
        try:
            while (ready := self._next()) is not None:
                cap = ready.cap
                t1 = time.monotonic()
                step = self.vo.track(ready.prepared)
                t2 = time.monotonic()
                sent = self._send(cap, step)
                t3 = time.monotonic()
                c.processed += 1
                c.sent += sent
                # waiting: for the features stage, then for the tracking to take the frame
                c.wait_ms.append(1e3 * ((ready.t_start - cap.t_capture) + (t1 - ready.t_ready)))
                c.vo_ms.append(1e3 * ((ready.t_ready - ready.t_start) + (t2 - t1)))
                c.e2e_ms.append(1e3 * (t3 - cap.t_capture))
                self.state = step.state.value
                for index, T_wc in step.backfill:
                    self.poses.setdefault(index, np.nan, T_wc)
                if step.T_wc is not None:
                    c.tracked += 1
                    self.poses.set(cap.frame.index, cap.frame.timestamp, step.T_wc)
                self.stats.append({**step.row, "sent": sent, "ms_wait": c.wait_ms[-1],
                                   "ms_vo": c.vo_ms[-1], "ms_e2e": c.e2e_ms[-1]})  # fmt: skip
                if step.state is State.LOST and self.vo.losses[-1:] == [cap.frame.index]:
                    log.warning("tracking lost at frame %d%s", cap.frame.index,
                                "; starting a new map" if self.config.reinit else "")  # fmt: skip
                if self.detector is not None and cap.t_capture >= next_detect:
                    next_detect = max(next_detect + period, cap.t_capture)
                    self._det_queue.put((cap, step))
        except Exception as exc:
            self._odometry_failed(exc)
        finally:
            self._tracking_done.set()
            self._det_queue.close(drain=True)

    def _place(self, box, step: Step) -> Placed | None:
        """Where a detection lies (:func:`place`: on the stereo depths inside the box, or
        failing them on the surface around it), in the tracking's pixels."""
        (u1, v1), (u2, v2) = self.vo.to_tracking_pixels([box[:2], box[2:]])
        K, baseline = self.vo.camera.K, self.vo.camera.baseline
        return place((u1, v1, u2, v2), step.frame, K, step.T_wc, baseline)

    def _detect(self) -> None:
        """Detection on the frames the tracking offers: a failure of the detector is logged
        and reported in the summary, and ends detection, never the odometry."""
        assert self.detector is not None
        _nicer(self.config.detect_nice)
        try:
            self._detect_frames()
        except Exception as exc:
            self.detector_error = f"{type(exc).__name__}: {exc}"
            log.error("the detector failed, detection stops: %s", self.detector_error)
            while self._det_queue.get() is not None:  # let the tracking hand on freely
                pass

    def _seen_and_detections(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The image the detector sees (enhanced or not) and its detections, in the
        worker process or here."""
        if self._detector_process is not None:
            return self._detector_process(image)
        if self.config.detect_enhance:
            image = enhance(image, FRONTENDS[self.config.frontend].enhancer)
        return image, self.detector(image)

    def _detect_frames(self) -> None:
        names, stereo = self.detector.names, not self.config.mono
        while (item := self._det_queue.get()) is not None:
            cap, step = item
            t0 = time.monotonic()
            image, det = self._seen_and_detections(cap.frame.image)
            self.counters.detect_ms.append(1e3 * (time.monotonic() - t0))
            self.counters.detector_runs += 1
            records = []
            for x1, y1, x2, y2, score, cls in det:
                at = None
                if stereo and step.T_wc is not None:
                    at = self._place((x1, y1, x2, y2), step)
                records.append({
                    "frame": cap.frame.index, "timestamp": cap.frame.timestamp,
                    "class": names[int(cls)], "score": round(float(score), 4),
                    "box": [round(float(v), 1) for v in (x1, y1, x2, y2)],
                    "pose": None if step.T_wc is None else step.T_wc.round(6).tolist(),
                    "position": None if at is None else at.position.round(4).tolist(),
                    "width_m": None if at is None else round(at.width_m, 4),
                    "height_m": None if at is None else round(at.height_m, 4),
                    "covariance": None if at is None else at.covariance.round(8).tolist(),
                })  # fmt: skip
            self.counters.detections += len(records)
            for sink in self.sinks:
                sink.detections(cap, step, records)
            if records and self.recorder is not None:
                self.recorder.add_detections(cap.frame.index, image, records)

    # -- running --------------------------------------------------------------------------

    @property
    def dropped(self) -> int:
        """Frames captured and never tracked: dropped by the queue, or prepared and left
        when the tracking stage failed."""
        return self._vo_queue.dropped + self._abandoned

    def status(self) -> dict[str, object]:
        c = self.counters
        recent = c.e2e_ms[-50:]
        out: dict[str, object] = {
            "frames_in": c.frames_in, "processed": c.processed, "dropped": self.dropped,
            "tracked": c.tracked, "state": self.state, "resets": self.vo.resets,
            "sent": c.sent, "detections": c.detections,
            "e2e_ms": float(np.median(recent)) if recent else None,
            "e2e_p95_ms": float(np.percentile(recent, 95)) if recent else None,
        }  # fmt: skip
        if self.mavlink is not None:
            peer = self.mavlink.peer
            out["autopilot"] = peer.autopilot if peer.heartbeats else "not heard"
        return out

    def warm_up(self) -> None:
        """Compile and cache what the first frame would otherwise pay for (JIT kernels, the
        networks' first runs, the detector's process) on a generated scene, before the
        camera starts."""
        self.vo.warm_up()
        if self.detector is None:
            return
        if self.config.detect_process and self._detector_process is None:
            d, enhance_it = self.detector, self.config.detect_enhance
            enhancer = FRONTENDS[self.config.frontend].enhancer if enhance_it else None
            second = None if d.classifier is None else d.classifier.path
            self._detector_process = DetectorProcess(d.path, d.threads, d.conf, d.iou, enhancer,
                                                     self.config.detect_nice, second)  # fmt: skip
        w, h = self.source.rig.left.size
        self._seen_and_detections(inspection_scene(h, w, seed=0))

    def run(self, stop: threading.Event, on_status: Callable[[dict], None] | None = None,
            status_every: float = 1.0, warm: bool = True) -> dict[str, object]:  # fmt: skip
        """Run to the end, once (the odometry's and the detector's worker processes stop
        with it); returns the summary (see :meth:`summary`). Its ``seconds`` run
        from the stages' start to the moment the last of them ended, not to the status
        loop's next tick after it. ``warm``: warm up first (off: the caller did)."""
        stages = [self._capture, self._odometry]
        if self.config.pipelined:
            stages.insert(1, self._features)
        if self.detector is not None:
            stages.append(self._detect)
        ended: list[float] = []
        all_ended = threading.Event()

        def timed(fn: Callable[[], None]) -> Callable[[], None]:
            def stage() -> None:
                try:
                    fn()
                finally:
                    ended.append(time.monotonic())  # list.append is atomic
                    if len(ended) == len(stages):
                        all_ended.set()

            return stage

        threads = [threading.Thread(target=timed(fn), name=fn.__name__, daemon=True)
                   for fn in stages]  # fmt: skip
        try:
            if warm:
                self.warm_up()
            began = self._began = time.monotonic()
            for t in threads:
                t.start()
            next_status = began + status_every
            while not all_ended.wait(0.05):  # a stop (SIGINT, SIGTERM) is seen at once
                if stop.is_set() or self._stop.is_set():
                    self._stop.set()
                self._watch()
                if on_status is not None and time.monotonic() >= next_status:
                    next_status += status_every
                    on_status(self.status())
            for t in threads:
                t.join()
            if on_status is not None:
                on_status(self.status())
            seconds = max(ended) - began
            if self.config.save_map is not None and self.error is None:
                self.vo.save_map(self.config.save_map, self.source.name)
        finally:  # the worker processes end with the run (a runtime runs once)
            self.vo.close()
            if self._detector_process is not None:
                self._detector_process.close()
                self._detector_process = None
        return self.summary(seconds, interrupted=stop.is_set())

    def trajectory(self) -> Trajectory:
        t, T = self.poses.timed()
        if not len(t):
            return Trajectory(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 4)))
        return Trajectory.from_matrices(t, T)

    def summary(self, seconds: float, interrupted: bool = False) -> dict[str, object]:
        """Counts, drops (``frames_in − processed`` exactly), latencies (ms) and the bound
        the end-to-end p95 is held to: 2 × the median odometry time + one frame period."""
        c = self.counters
        vo = _percentiles(c.vo_ms)
        e2e = _percentiles(c.e2e_ms)
        period_ms = 1e3 * self.source.period
        bound = None if vo["median"] is None else 2 * vo["median"] + period_ms
        out: dict[str, object] = {
            "source": self.source.name, "frontend": self.config.frontend,
            "mode": "mono" if self.config.mono else "stereo", "seconds": seconds,
            "interrupted": interrupted, "error": self.error,
            "frames_in": c.frames_in, "processed": c.processed, "dropped": self.dropped,
            "dropped_frames": sorted(self._dropped_frames),
            "tracked": c.tracked, "losses": list(self.vo.losses), "resets": self.vo.resets,
            "poses_sent": c.sent, "stale_not_sent": c.stale,
            "corrupt_frames": sorted(self._corrupt_frames), "events": list(self.events),
            "frame_period_ms": period_ms,
            "processed_fps": c.processed / seconds if seconds > 0 else None,
            "latency_ms": {"end_to_end": e2e, "queue_wait": _percentiles(c.wait_ms),
                           "odometry": vo, "detector": _percentiles(c.detect_ms)},
            "latency_bound_ms": bound,
            "latency_within_bound": None if bound is None else bool(e2e["p95"] <= bound),
            "detector_runs": c.detector_runs, "detector_dropped": self._det_queue.dropped,
            "detections": c.detections, "detector_error": self.detector_error,
            "classifier": None if self.detector is None or self.detector.classifier is None
            else str(self.detector.classifier.path),
            "camera_reconnects": getattr(self.source, "reconnects", 0),
            "loops_closed": self.vo.loops_closed,
            "map_loaded": None if self.config.load_map is None else str(self.config.load_map),
            "localised": None if self.config.load_map is None else not self.vo.localising,
            "map_saved": None if self.config.save_map is None or self.error is not None
            else str(self.config.save_map),
        }  # fmt: skip
        if self.mavlink is not None:
            peer = self.mavlink.peer
            out["mavlink"] = {
                "address": self.mavlink.address,
                "sent": self.mavlink.sent_poses,
                "failed_sends": self.mavlink.failed_sends,
                "connections_lost": self.mavlink.connections_lost,
                "reconnects": self.mavlink.reconnects,
                "garbage_received": peer.garbage,
                "autopilot_heartbeats": peer.heartbeats,
                "autopilot": peer.autopilot,
                "system_status": peer.system_status,
                "attitudes_received": peer.attitudes,
                "frames_with_gravity": c.with_gravity,
            }
        if self.udp is not None:
            out["udp"] = {"sent": self.udp.sent, "failed": self.udp.failed}
        return out
