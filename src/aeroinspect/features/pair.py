"""The right image of a stereo pair extracted in a second process.

Extracting the two images of a pair on two threads of one process leaves them fighting
for the interpreter lock: an ORB extraction is ~30 % Python (the per-level glue, a
``cv2.KeyPoint`` per keypoint), and on 2 cores a EuRoC pair took 13.1 ms on two threads
against 10.2 ms for one image alone, while two processes extracted at 11.3 ms each. So
:class:`RightImageWorker` keeps a process that rectifies, enhances and extracts the
right image and smooths the levels stereo matching compares, while the calling process
does the left one; the image goes in and everything comes back through one block of
shared memory (no pickling of arrays), so a frame costs two short pipe messages.

The worker is a fresh interpreter (:mod:`aeroinspect.workers`) started on the first pair;
it runs the same code as the thread path, and gives the same bytes, for
either front end (the odometry keeps the learned one on a thread: its network leaves the
lock free, and with the parent's torch on two threads the worker ran slower). It
stops with :meth:`RightImageWorker.close`, when its owner is collected, or when its
parent is gone (the socket closes). An error in the worker is raised in
the caller with the worker's message; a worker that died is reported as such.
"""

import contextlib
import subprocess
import sys
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from multiprocessing import resource_tracker
from multiprocessing.connection import Connection
from multiprocessing.shared_memory import SharedMemory
from pathlib import Path

import cv2
import numpy as np

from aeroinspect import workers
from aeroinspect.errors import InputError
from aeroinspect.features.frontend import FrontEnd, Runner, make_runner
from aeroinspect.features.matching import SmoothedPyramid
from aeroinspect.features.orb import Features, ORBConfig


def stereo_octaves(features: Features, near: int) -> np.ndarray:
    """The octaves stereo matching compares for an image's keypoints: 0, theirs and, for
    the right image (``near`` 1), those next to them (a pair's octaves differ by ≤ 1)."""
    octaves = np.unique(features.octave)
    return np.concatenate([[0], *(octaves + k for k in range(-near, near + 1))])


def extract_for_stereo(
    runner: Runner,
    image: np.ndarray,
    near: int,
    prepare: Callable[[np.ndarray], np.ndarray] | None = None,
) -> tuple[Features, SmoothedPyramid]:
    """One image of a stereo pair (``near`` 1 for the right one): ``prepare`` (its
    rectification) applied, enhanced and extracted, with the smoothed levels stereo
    matching will compare made (:func:`stereo_octaves`) — in this process or the worker."""
    if prepare is not None:
        image = prepare(image)
    enhanced, features, levels = runner.with_levels(image)
    smoothed = SmoothedPyramid(runner.extractor, enhanced, levels=levels)
    return features, smoothed.prepare(stereo_octaves(features, near))


@dataclass(frozen=True)
class RunnerSpec:
    """What the worker builds its runner from (:func:`~aeroinspect.features.make_runner`
    with one network thread): the front end, the ORB settings, the keypoint model."""

    frontend: FrontEnd
    orb: ORBConfig = field(default_factory=ORBConfig)
    keypoint_model: Path | None = None


@dataclass(frozen=True)
class _Layout:
    """Where each array lives in the shared block: the input image, the enhanced image's
    pyramid (uint8), its smoothed levels (float32) and up to ``capacity`` features with
    descriptors of ``descriptor`` (width, dtype name)."""

    size: tuple[int, int]  # (w, h)
    level_shapes: tuple[tuple[int, int], ...]
    capacity: int
    descriptor: tuple[int, str]

    def fields(self) -> list[tuple[str, tuple[int, ...], type]]:
        w, h = self.size
        n = self.capacity
        out = [("input", (h, w), np.uint8)]
        out += [(f"level{k}", s, np.uint8) for k, s in enumerate(self.level_shapes)]
        out += [(f"smooth{k}", s, np.float32) for k, s in enumerate(self.level_shapes)]
        out += [
            ("xy", (n, 2), np.float32),
            ("octave", (n,), np.int32),
            ("scale", (n,), np.float32),
            ("angle", (n,), np.float32),
            ("response", (n,), np.float32),
            ("descriptors", (n, self.descriptor[0]), np.dtype(self.descriptor[1]).type),
            ("second_pass", (n,), np.bool_),
        ]
        return out

    def nbytes(self) -> int:
        return sum(_padded(int(np.prod(s)) * np.dtype(t).itemsize) for _, s, t in self.fields())

    def views(self, buffer: memoryview) -> dict[str, np.ndarray]:
        views, at = {}, 0
        for name, shape, dtype in self.fields():
            count = int(np.prod(shape))
            views[name] = np.ndarray(shape, dtype, buffer=buffer, offset=at)
            at += _padded(count * np.dtype(dtype).itemsize)
        return views


def _padded(nbytes: int) -> int:
    return -(-nbytes // 64) * 64  # cache-line aligned


_FEATURE_FIELDS = ("xy", "octave", "scale", "angle", "response", "descriptors", "second_pass")


def serve(conn: Connection) -> None:
    """The worker's loop (:func:`aeroinspect.workers.start`): the block's name and the
    settings first, then one message per image (None, or the caller gone, stops it). The
    process has one core's work: OpenCV, torch and the network get one thread each."""
    try:
        name, layout, spec, prepare = conn.recv()
    except EOFError:
        return
    cv2.setNumThreads(1)
    shm = SharedMemory(name)
    # the block is the caller's: this process's resource tracker must not unlink it
    resource_tracker.unregister(shm._name, "shared_memory")
    views = layout.views(shm.buf)
    runner = make_runner(spec.frontend, spec.orb, spec.keypoint_model, threads=1)
    if "torch" in sys.modules:  # the learned front end's selection runs in torch
        sys.modules["torch"].set_num_threads(1)
    try:
        while True:
            try:
                if conn.recv() is None:
                    break
            except EOFError:
                break
            try:
                conn.send(("ok", *_extract(runner, views, prepare)))
            except Exception as exc:  # reported to the caller, which raises it
                conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        views.clear()
        shm.close()


def _extract(runner: Runner, views: dict, prepare) -> tuple:
    features, smoothed = extract_for_stereo(runner, views["input"], 1, prepare)
    for k, level in enumerate(smoothed.levels):
        views[f"level{k}"][...] = level
    for k, level in smoothed.done.items():
        views[f"smooth{k}"][...] = level
    n = len(features)
    if n > len(views["xy"]):
        raise ValueError(f"{n} features: more than the {len(views['xy'])} the shared block holds")
    for name in _FEATURE_FIELDS:
        views[name][:n] = getattr(features, name)
    return n, features.thresholds, features.second_pass_cells, tuple(sorted(smoothed.done))


class _ExtractionError(RuntimeError):
    """The worker raised while extracting an image (it goes on serving)."""


class _Job:
    """A submitted image; :meth:`result` waits for its features and smoothed levels."""

    def __init__(self, worker: "RightImageWorker") -> None:
        self._worker = worker

    def result(self) -> tuple[Features, SmoothedPyramid]:
        return self._worker._collect()


class RightImageWorker:
    """Extracts the right images of a stereo pair in a worker process (the module notes):
    :meth:`submit` an image (the worker applies ``prepare``, the rectification, first),
    then the job's ``result()`` gives the image's features and a :class:`SmoothedPyramid`
    whose levels live in the shared block — valid until the next :meth:`submit`. One
    image at a time. ``runner``: the caller's runner of the same ``spec`` (its pyramid's
    sizes and descriptors lay out the block; the worker builds its own from ``spec``)."""

    def __init__(
        self,
        runner: Runner,
        spec: RunnerSpec,
        size: tuple[int, int],
        prepare: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> None:
        self._runner = runner
        w, h = size
        blank = np.zeros((h, w), np.uint8)
        shapes = tuple(level.shape for level in runner.extractor.pyramid(blank))
        width, dtype = runner.descriptor
        self._layout = _Layout(size, shapes, spec.orb.n_features, (width, np.dtype(dtype).str))
        self._args = (spec, prepare)
        self._process = None
        self._pending = False

    def _start(self) -> None:
        self._shm = SharedMemory(create=True, size=self._layout.nbytes())
        self._views = self._layout.views(self._shm.buf)
        self._process, self._conn = workers.start("aeroinspect.features.pair:serve")
        self._conn.send((self._shm.name, self._layout, *self._args))
        self._finalizer = weakref.finalize(
            self, _stop, self._process, self._conn, self._shm, self._views
        )

    def submit(self, image: np.ndarray) -> _Job:
        w, h = self._layout.size
        if image.shape != (h, w) or image.dtype != np.uint8:
            raise InputError(f"right image {image.shape} {image.dtype}: expected ({h}, {w}) uint8")
        if self._pending:  # the caller failed before collecting it: drop that result
            with contextlib.suppress(_ExtractionError):
                self._collect()
        if self._process is None:
            self._start()
        self._views["input"][...] = image
        try:
            self._conn.send(1)
        except (BrokenPipeError, OSError):
            raise RuntimeError(self._died()) from None
        self._pending = True
        return _Job(self)

    def _died(self) -> str:
        code = workers.exit_status(self._process)
        return f"the right-image extraction process stopped (exit status {code})"

    def _collect(self) -> tuple[Features, SmoothedPyramid]:
        self._pending = False
        try:
            status, *rest = self._conn.recv()
        except (EOFError, OSError):
            raise RuntimeError(self._died()) from None
        if status == "error":
            raise _ExtractionError(f"right-image extraction failed: {rest[0]}")
        n, thresholds, cells, smoothed = rest
        v = self._views
        copies = {name: v[name][:n].copy() for name in _FEATURE_FIELDS}
        features = Features(**copies, thresholds=tuple(thresholds), second_pass_cells=cells)
        levels = [v[f"level{k}"] for k in range(len(self._layout.level_shapes))]
        pyramid = SmoothedPyramid(self._runner.extractor, levels[0], levels=levels)
        pyramid.done.update({k: v[f"smooth{k}"] for k in smoothed})
        return features, pyramid

    def close(self) -> None:
        """Stop the worker and free the shared block (the object can start a new one)."""
        if self._process is not None:
            self._finalizer()
            self._process = None
            self._pending = False


def _stop(process: subprocess.Popen, conn: Connection, shm: SharedMemory, views: dict) -> None:
    workers.stop(process, conn)
    views.clear()  # the arrays hold the buffer; the block cannot close under them
    with contextlib.suppress(BufferError):  # a caller still holds a level view: unlink anyway
        shm.close()
    shm.unlink()
