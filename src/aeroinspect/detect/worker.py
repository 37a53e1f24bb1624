"""The onboard detector in a process of its own.

In the onboard runtime the detector shares two cores with the odometry. ONNX Runtime
leaves the interpreter lock free while the network runs, but the rest of a detection —
the enhancement's NumPy and OpenCV glue, the letterbox, the post-processing and NMS in
torch — holds it, and on a thread of the odometry's process each such stretch is time
the tracking and feature threads wait for the lock: with AMCD at 5 Hz on a thread the
pipelined odometry's sustainable rate fell by about a tenth (EuRoC, session 30: 0.90×
the serial odometry against 1.02× with no detector). :class:`DetectorProcess` runs
enhancement and detection in a worker process (:mod:`aeroinspect.workers`) started at a
lower CPU priority (``nice``: where the two compete for a core the odometry gets it),
so the odometry's lock is the odometry's. The image goes over the socket (a 752×480
frame pickles in well under a millisecond, five times a second) and the enhanced image
the detector saw comes back with its boxes, for the recording's crops.

Detections are the same as :class:`~aeroinspect.detect.deploy.OnnxDetector`'s on
``enhance(image, enhancer)`` (a test holds them equal). An error in the worker is raised
in the caller with the worker's message; a worker that died is reported as such.
"""

import os
import weakref
from multiprocessing.connection import Connection
from pathlib import Path

import numpy as np

from aeroinspect import workers
from aeroinspect.errors import AeroinspectError, InputError


class DetectorError(RuntimeError):
    """The detector process failed on an image or stopped (not the user's input: a bug
    or a crash, reported with the worker's message)."""


def serve(conn: Connection) -> None:
    """The worker's loop: the settings first (answered with the class names or the error
    that loading the model raised), then one image per message."""
    try:
        path, threads, conf, iou, enhancer, nice, classifier = conn.recv()
    except EOFError:
        return
    if nice > 0:  # before any thread starts: ONNX Runtime's and torch's inherit it
        os.nice(nice)  # raising one's own nice value is always allowed
    import cv2
    import torch

    cv2.setNumThreads(1)
    torch.set_num_threads(1)
    from aeroinspect.detect.deploy import OnnxDetector
    from aeroinspect.enhance import enhance

    try:
        second = None if classifier is None else Path(classifier)
        detector = OnnxDetector(Path(path), threads, conf, iou, second)
    except Exception as exc:
        conn.send(("error", str(exc) if isinstance(exc, AeroinspectError) else repr(exc)))
        return
    conn.send(("ok", detector.names))
    while True:
        try:
            image = conn.recv()
        except EOFError:
            return
        if image is None:
            return
        try:
            seen = image if enhancer is None else enhance(image, enhancer)
            conn.send(("ok", seen, detector(seen)))
        except Exception as exc:  # reported to the caller, which raises it
            conn.send(("error", f"{type(exc).__name__}: {exc}"))


class DetectorProcess:
    """:class:`~aeroinspect.detect.deploy.OnnxDetector` (``path``, ``threads``, ``conf``,
    ``iou``, ``classifier``) in a worker process started at once, at ``nice`` lower CPU
    priority; the worker enhances each image with ``enhancer`` (None: as it is) before
    detecting.
    Calling it with an image gives ``(seen, det)``: the image the network saw and its
    ``(n, 6)`` rows. One image at a time. A model that does not load raises its
    :class:`InputError` here."""

    def __init__(
        self,
        path: Path,
        threads: int = 1,
        conf: float = 0.25,
        iou: float = 0.5,
        enhancer: str | None = None,
        nice: int = 0,
        classifier: Path | None = None,
    ) -> None:
        self._process, self._conn = workers.start("aeroinspect.detect.worker:serve")
        self._finalizer = weakref.finalize(self, workers.stop, self._process, self._conn)
        second = None if classifier is None else str(classifier)
        self._conn.send((str(path), threads, conf, iou, enhancer, nice, second))
        status, answer = self._receive()
        if status == "error":
            self.close()
            raise InputError(answer)
        self.names: tuple[str, ...] = tuple(answer)

    def _stopped(self) -> DetectorError:
        code = workers.exit_status(self._process)
        return DetectorError(f"the detector process stopped (exit status {code})")

    def _receive(self) -> tuple:
        try:
            return self._conn.recv()
        except (EOFError, OSError):
            raise self._stopped() from None

    def __call__(self, image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        try:
            self._conn.send(image)
        except OSError:  # (BrokenPipeError is one)
            raise self._stopped() from None
        status, *rest = self._receive()
        if status == "error":
            raise DetectorError(f"detection failed: {rest[0]}")
        seen, det = rest
        return seen, det

    def close(self) -> None:
        """Stop the worker (idempotent)."""
        self._finalizer()

    def __enter__(self) -> "DetectorProcess":
        return self

    def __exit__(self, *exc) -> None:
        self.close()
