"""A stereo frame for tracking: left features with stereo depth where the pair matched."""

import time
from collections.abc import Callable
from concurrent.futures import Executor
from dataclasses import dataclass

import numpy as np

from aeroinspect.features import Features, Runner, stereo_match
from aeroinspect.features.frame import StereoFrame
from aeroinspect.features.matching import SmoothedPyramid
from aeroinspect.features.pair import RightImageWorker, extract_for_stereo


@dataclass(frozen=True)
class StereoCamera:
    """Rectified pinhole pair: left intrinsics and baseline (metres)."""

    fx: float
    fy: float
    cx: float
    cy: float
    baseline: float
    width: int
    height: int

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])


def make_stereo_frame(
    runner: Runner,
    camera: StereoCamera,
    left: np.ndarray,
    right: np.ndarray,
    index: int,
    timestamp: float,
    max_depth_baselines: float = 40.0,
    pool: Executor | None = None,
    prepare_right: Callable[[np.ndarray], np.ndarray] | None = None,
    prepare_left: Callable[[np.ndarray], np.ndarray] | None = None,
    right_worker: RightImageWorker | None = None,
    right_runner: Runner | None = None,
    timings: dict | None = None,
) -> StereoFrame:
    """Extract both images with the front end and triangulate the stereo matches. With a
    ``pool`` the right image is extracted on one of its threads while this one extracts
    the left (the front ends are stateless, and OpenCV, ONNX Runtime and the compiled
    kernels release the GIL); the result is the same. ``prepare_right``: applied to the
    right image first, on the thread that extracts it (its rectification);
    ``prepare_left`` likewise to the left image, on this thread once the right image's job
    has started (so the two rectifications overlap too). With a ``right_worker`` the right
    image is extracted in its process instead (which applies its own rectification;
    ``prepare_right`` is then unused), the ``pool`` only splitting stereo matching.
    ``right_runner``: a runner of the same front end for the right image (the learned
    network's own ORT session: two threads sharing one session ran a EuRoC pair in 47 ms,
    each with its own in 34, as fast as one image alone). ``timings``, if given, gets
    ``right_wait_ms``: how long this thread waited for the right image once its own was
    done (the other core's work on this frame's path; no CPU time of this thread)."""

    def extract(image: np.ndarray, near: int) -> tuple[Features, SmoothedPyramid]:
        """Features and the smoothed levels stereo matching will compare at their octaves
        (for the right image also those next to them: a pair's octaves differ by ≤ 1)."""
        mine = right_runner if near and right_runner is not None else runner
        return extract_for_stereo(mine, image, near, prepare_right if near else prepare_left)

    wait = 0.0
    if right_worker is not None or pool is not None:
        job = right_worker.submit(right) if right_worker else pool.submit(extract, right, 1)
        fl, sl = extract(left, 0)
        t = time.perf_counter()
        fr, sr = job.result()
        wait = time.perf_counter() - t
    else:
        (fl, sl), (fr, sr) = extract(left, 0), extract(right, 1)
    if timings is not None:
        timings["right_wait_ms"] = 1e3 * wait
    matches = stereo_match(
        fl, fr, sl.image, sr.image, runner.extractor,
        max_disparity=camera.fx * camera.baseline / 0.1, levels=(sl, sr), pool=pool,
    )  # fmt: skip
    points = np.full((len(fl), 3), np.nan)
    z = camera.fx * camera.baseline / matches.disparity
    near = z < max_depth_baselines * camera.baseline
    idx, z = matches.left[near], z[near]
    uv = fl.xy[idx]
    points[idx, 0] = (uv[:, 0] - camera.cx) * z / camera.fx
    points[idx, 1] = (uv[:, 1] - camera.cy) * z / camera.fy
    points[idx, 2] = z
    return StereoFrame(index, timestamp, fl, points)
