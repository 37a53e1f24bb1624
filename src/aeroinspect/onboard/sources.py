"""Where onboard frames come from: a live camera (V4L2 index or device, video file,
RTSP/HTTP stream) or a dataset replayed at its own rate, both yielding :class:`Captured`."""

import logging
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from aeroinspect.camera import CameraRig
from aeroinspect.datasets.base import Frame, Sequence
from aeroinspect.errors import InputError

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Captured:
    """A frame and the moment it was captured (``time.monotonic()``). ``frame.index`` counts
    captured frames; ``frame.timestamp`` is the capture time in seconds (the dataset's own
    timestamp for a replay, the UNIX time for a camera)."""

    frame: Frame
    t_capture: float


class CameraLostError(InputError):
    """The camera gave no frame for longer than the timeout."""


class ReplaySource:
    """A dataset played as if it were a camera: each frame is loaded ahead, then released
    at its own timestamp (divided by ``speed``) on the monotonic clock."""

    def __init__(self, sequence: Sequence, speed: float = 1.0, mono: bool = False) -> None:
        if speed <= 0:
            raise InputError(f"replay speed must be > 0 (got {speed:g})")
        self.sequence, self.speed, self.mono = sequence, speed, mono
        self.rig = sequence.rig
        self.name = str(sequence.path)
        stamps = sequence.timestamps
        self.period = float(np.median(np.diff(stamps))) / speed if len(stamps) > 1 else 0.05

    def frames(self, stop: threading.Event) -> Iterator[Captured]:
        stamps = self.sequence.timestamps
        start = time.monotonic()
        for i in range(len(self.sequence)):
            frame = self.sequence.frame(i)
            if self.mono and frame.right is not None:
                frame = Frame(frame.index, frame.timestamp, frame.image)
            release = start + (stamps[i] - stamps[0]) / self.speed
            if stop.wait(max(0.0, release - time.monotonic())):
                return
            yield Captured(frame, time.monotonic())


def _is_device(src: str) -> bool:
    return src.isdigit() or src.startswith("/dev/")


def _is_stream(src: str) -> bool:
    return "://" in src


class CameraSource:
    """OpenCV capture of ``src``: a V4L2 index (``0``) or device (``/dev/video0``), a video
    file, or an RTSP/HTTP URL. A stereo rig expects side-by-side frames (left half, right
    half). A camera or stream that stops giving frames is reopened every ``retry`` seconds;
    after ``timeout`` seconds without a frame :class:`CameraLostError` is raised. A video file
    simply ends."""

    def __init__(self, src: str, rig: CameraRig, timeout: float = 5.0, retry: float = 0.5) -> None:
        self.src, self.rig, self.timeout, self.retry = src, rig, timeout, retry
        self.name = f"camera {src}"
        self.live = _is_device(src) or _is_stream(src)
        if not self.live and not Path(src).is_file():
            raise InputError(f"{src}: no such camera, video file or stream URL")
        self.period = 1.0 / rig.rate if rig.rate else 1.0 / 30.0
        self.reconnects = 0
        probe = self._open()  # fail early; opened again when the run starts, so that no
        if probe is None:  # frames go stale in a buffer while the pipeline warms up
            raise InputError(f"{self.name}: cannot be opened")
        probe.release()
        self._cap: cv2.VideoCapture | None = None

    def _open(self) -> cv2.VideoCapture | None:
        ms = int(1000 * min(self.timeout, 5.0))
        params = [cv2.CAP_PROP_OPEN_TIMEOUT_MSEC, ms, cv2.CAP_PROP_READ_TIMEOUT_MSEC, ms]
        if _is_device(self.src):
            index = int(self.src) if self.src.isdigit() else self.src
            cap = cv2.VideoCapture(index, cv2.CAP_V4L2)
        else:
            cap = cv2.VideoCapture(self.src, cv2.CAP_FFMPEG, params)
        if not cap.isOpened():
            cap.release()
            return None
        return cap

    def _split(self, image: np.ndarray, index: int, stamp: float) -> Frame:
        w, h = self.rig.left.size
        if self.rig.stereo:
            if image.shape[1] != 2 * w or image.shape[0] != h:
                raise InputError(
                    f"{self.name}: frame is {image.shape[1]}×{image.shape[0]}, a side-by-side "
                    f"stereo pair of {w}×{h} cameras is {2 * w}×{h}"
                )
            return Frame(index, stamp, image[:, :w].copy(), image[:, w:].copy())
        return Frame(index, stamp, image)

    def _reconnect(self, stop: threading.Event, last_good: float) -> bool:
        """Reopen until it works (True), ``stop`` is set or the timeout passes (False)."""
        attempt = 0
        while not stop.is_set():
            waited = time.monotonic() - last_good
            if waited > self.timeout:
                return False
            attempt += 1
            log.warning(
                "%s: no frame for %.1f s; reconnecting (attempt %d)", self.name, waited, attempt
            )
            if self._cap is not None:
                self._cap.release()
            self._cap = self._open()
            if self._cap is not None:
                self.reconnects += 1
                return True
            stop.wait(self.retry)
        return False

    def frames(self, stop: threading.Event) -> Iterator[Captured]:
        index, last_good = 0, time.monotonic()
        self._cap = self._open()
        try:
            while not stop.is_set():
                ok, image = self._cap.read() if self._cap is not None else (False, None)
                if ok:
                    t = time.monotonic()
                    last_good = t
                    yield Captured(self._split(image, index, time.time()), t)
                    index += 1
                    continue
                if not self.live:
                    return  # the end of a video file
                if not self._reconnect(stop, last_good):
                    if stop.is_set():
                        return
                    raise CameraLostError(
                        f"{self.name}: no frame for {self.timeout:g} s after "
                        f"{index} frames; stopped"
                    )
        finally:
            if self._cap is not None:
                self._cap.release()
