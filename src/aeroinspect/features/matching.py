"""Descriptor matching: nearest neighbours (Hamming for ORB, the angle on the same scale for
learned descriptors) with a ratio test and ORB-SLAM's rotation consistency check, and
stereo matching along the rows of a rectified pair."""

from concurrent.futures import Executor
from dataclasses import dataclass

import cv2
import numpy as np

from aeroinspect.errors import ConfigError
from aeroinspect.features._kernels import (
    nearest_per_row,
    paired_hamming,
    stereo_refine,
    stereo_row_nearest,
    stereo_row_pairs,
)
from aeroinspect.features.orb import Features, ORBExtractor


def hamming_matrix(desc1: np.ndarray, desc2: np.ndarray) -> np.ndarray:
    """All Hamming distances ``(N1, N2) int32`` between two sets of ``(N, 32) uint8`` rows,
    as |a| + |b| − 2·a·b over the unpacked bits (one BLAS product, exact in float32)."""
    a = np.unpackbits(desc1, axis=1).astype(np.float32)
    b = np.unpackbits(desc2, axis=1).astype(np.float32)
    return (a.sum(1)[:, None] + b.sum(1)[None, :] - 2.0 * (a @ b.T)).astype(np.int32)


HAMMING_SCALE = 256.0 / np.pi


def _same_kind(desc1: np.ndarray, desc2: np.ndarray) -> bool:
    """True for binary descriptors, False for learned ones; refuses a mix."""
    if desc1.dtype != desc2.dtype or desc1.shape[1:] != desc2.shape[1:]:
        raise ConfigError(
            f"cannot compare {desc1.dtype} descriptors of width {desc1.shape[1:]} with "
            f"{desc2.dtype} ones of width {desc2.shape[1:]} (ORB bits and learned vectors differ)"
        )
    return desc1.dtype == np.uint8


def _angle_scale(l2: np.ndarray) -> np.ndarray:
    """L2 distance between unit vectors → their angle on the Hamming scale."""
    return (HAMMING_SCALE * 2.0 * np.arcsin(np.clip(l2 / 2.0, 0.0, 1.0))).astype(np.float32)


def descriptor_distances(desc1: np.ndarray, desc2: np.ndarray) -> np.ndarray:
    """All distances ``(N1, N2)`` on the Hamming scale, so one threshold serves both kinds
    of descriptor. Binary ``(N, 32) uint8`` rows: the Hamming distance (int32). Unit
    vectors ``(N, D) float32`` (learned descriptors): the angle θ between them as
    256·θ/π (float32) — the expected Hamming distance of their 256-bit random-hyperplane
    hashes (0: the same direction, 128: orthogonal)."""
    if _same_kind(desc1, desc2):
        return hamming_matrix(desc1, desc2)
    cos = np.clip(desc1.astype(np.float32) @ desc2.astype(np.float32).T, -1.0, 1.0)
    return (HAMMING_SCALE * np.arccos(cos)).astype(np.float32)


def _binary_words(desc1: np.ndarray, desc2: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Binary descriptors as ``(N, W) uint64`` words for the compiled popcounts; None for
    learned ones or widths that are not whole words."""
    if not _same_kind(desc1, desc2) or desc1.shape[1] % 8:
        return None
    words = desc1.shape[1] // 8
    return tuple(np.ascontiguousarray(d).view(np.uint64).reshape(-1, words) for d in (desc1, desc2))


def row_distances(desc1: np.ndarray, desc2: np.ndarray) -> np.ndarray:
    """Distances between paired rows (row i with row i), on the Hamming scale."""
    if _same_kind(desc1, desc2):
        words = _binary_words(desc1, desc2)
        if words is not None:  # 64-bit words, counted by a compiled popcount
            return paired_hamming(*words)
        return np.unpackbits(desc1 ^ desc2, axis=1).sum(axis=1)
    cos = np.clip(np.einsum("ij,ij->i", desc1, desc2), -1.0, 1.0)
    return (HAMMING_SCALE * np.arccos(cos)).astype(np.float32)


def descriptor_matches(
    desc1: np.ndarray,
    desc2: np.ndarray,
    ratio: float = 0.8,
    max_distance: float = 256,
    mutual: bool = False,
) -> tuple[np.ndarray, np.ndarray]:
    """Nearest neighbours of ``desc1`` rows among ``desc2`` rows: Hamming distance for
    binary descriptors, the angle on the Hamming scale for learned ones
    (:func:`descriptor_distances`; found by L2, which orders unit vectors the same way).

    Keeps a match when best < ``ratio`` · second best and best ≤ ``max_distance``; with
    ``mutual`` also when it is the nearest the other way. Returns pairs ``(M, 2) int64``
    (index in 1, index in 2) and their distances ``(M,)`` (int32 Hamming or float32).
    """
    binary = _same_kind(desc1, desc2)
    if len(desc1) == 0 or len(desc2) < 2:
        return np.zeros((0, 2), np.int64), np.zeros(0, np.int32 if binary else np.float32)
    norm, dtype = (cv2.NORM_HAMMING, cv2.CV_32S) if binary else (cv2.NORM_L2, cv2.CV_32F)
    dist, idx = cv2.batchDistance(desc1, desc2, dtype, normType=norm, K=2)
    if not binary:
        dist = _angle_scale(dist)
    ok = (dist[:, 0] < ratio * dist[:, 1]) & (dist[:, 0] <= max_distance)
    if mutual:
        _, back = cv2.batchDistance(desc2, desc1, dtype, normType=norm, K=1)
        ok &= back[idx[:, 0], 0] == np.arange(len(desc1))
    rows = np.flatnonzero(ok)
    return np.stack([rows, idx[rows, 0]], axis=1).astype(np.int64), dist[rows, 0]


def descriptor_neighbours(
    query: np.ndarray, train: np.ndarray, k: int, max_distance: float = 256
) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` nearest ``train`` rows of each ``query`` row, with no ratio test (for
    voting, where a repeated texture leaves the right match second or third): pairs
    ``(M, 2) int64`` (index in query, index in train) within ``max_distance`` on the
    Hamming scale, and their distances ``(M,)``."""
    binary = _same_kind(query, train)
    k = min(k, len(train))
    if len(query) == 0 or k == 0:
        return np.zeros((0, 2), np.int64), np.zeros(0, np.int32 if binary else np.float32)
    norm, dtype = (cv2.NORM_HAMMING, cv2.CV_32S) if binary else (cv2.NORM_L2, cv2.CV_32F)
    dist, idx = cv2.batchDistance(query, train, dtype, normType=norm, K=k)
    if not binary:
        dist = _angle_scale(dist)
    rows, cols = np.nonzero((dist <= max_distance) & (idx >= 0))
    return np.stack([rows, idx[rows, cols]], axis=1).astype(np.int64), dist[rows, cols]


def rotation_consistent(
    angle1: np.ndarray, angle2: np.ndarray, bins: int = 30, min_share: float = 0.1
) -> np.ndarray:
    """Mask of matches whose rotation (angle1 − angle2) falls in one of the three most
    populated of ``bins`` histogram bins; the 2nd and 3rd count only if they hold at least
    ``min_share`` of the 1st (ORB-SLAM's check)."""
    if angle1.size == 0:
        return np.zeros(0, dtype=bool)
    rot = np.mod(angle1 - angle2, 360.0)
    b = np.rint(rot * bins / 360.0).astype(np.int64) % bins
    counts = np.bincount(b, minlength=bins)
    top = np.argsort(-counts, kind="stable")[:3]
    keep = [top[0]] + [t for t in top[1:] if counts[t] >= min_share * counts[top[0]]]
    return np.isin(b, keep)


@dataclass(frozen=True)
class StereoMatches:
    """Left index, right index, disparity (level-0 px, left x − right x) and SAD cost."""

    left: np.ndarray
    right: np.ndarray
    disparity: np.ndarray
    sad: np.ndarray

    def __len__(self) -> int:
        return len(self.left)


_NO_LEVEL = np.zeros((0, 0), np.float32)


class SmoothedPyramid:
    """The levels stereo matching compares: an image's pyramid as float32, smoothed by a
    Gaussian of σ ``sigma`` px, each made on first use; :meth:`prepare` makes some ahead
    (on the thread that extracted the image, while the other image is extracted)."""

    def __init__(
        self,
        extractor: ORBExtractor,
        image: np.ndarray,
        sigma: float = 1.0,
        levels: list[np.ndarray] | None = None,
    ) -> None:
        """``levels``: ``extractor.pyramid(image)`` when the caller has it already."""
        if levels is None:
            levels = extractor.pyramid(image)
        elif levels[0] is not image:
            raise ConfigError("SmoothedPyramid: the levels given are not this image's")
        self.levels, self.sigma, self.done = levels, sigma, {}
        if sigma > 0:  # GaussianBlur's own kernel for float images (size 2·⌈4σ⌉ + 1)
            self._kernel = cv2.getGaussianKernel(int(round(8 * sigma + 1)) | 1, sigma, cv2.CV_32F)
        self.image = image

    def prepare(self, octaves: np.ndarray) -> "SmoothedPyramid":
        for k in np.unique(octaves):
            if 0 <= k < len(self.levels):
                self[int(k)]
        return self

    def levels_for(self, octaves: np.ndarray) -> tuple[np.ndarray, ...]:
        """Every level as a tuple (0×0 where not in ``octaves``), as the compiled
        refinement takes them."""
        wanted = set(np.unique(octaves).tolist())
        return tuple(self[k] if k in wanted else _NO_LEVEL for k in range(len(self.levels)))

    def __getitem__(self, k: int) -> np.ndarray:
        if k not in self.done:
            level = self.levels[k]
            if self.sigma > 0:  # straight from uint8: no float copy of the level first
                self.done[k] = cv2.sepFilter2D(level, cv2.CV_32F, self._kernel, self._kernel)
            else:
                self.done[k] = level.astype(np.float32)
        return self.done[k]


def _in_halves(fn, n: int, pool: Executor | None) -> tuple[np.ndarray, ...]:
    """``fn(slice)`` over ``n`` items, the second half on the pool's thread while this one
    does the first (the kernels release the GIL), the arrays it returns joined in order;
    all here without a pool or with fewer than 2 items."""
    if pool is None or n < 2:
        return fn(slice(None))
    job = pool.submit(fn, slice(n // 2, None))
    mine = fn(slice(0, n // 2))
    return tuple(np.concatenate(p) for p in zip(mine, job.result(), strict=True))


def stereo_match(
    left: Features,
    right: Features,
    left_image: np.ndarray,
    right_image: np.ndarray,
    extractor: ORBExtractor,
    max_disparity: float = 128.0,
    min_disparity: float = 0.0,
    max_hamming: int = 75,
    half_window: int = 5,
    search: int = 5,
    prefilter: float = 1.0,
    levels: tuple[SmoothedPyramid, SmoothedPyramid] | None = None,
    pool: Executor | None = None,
) -> StereoMatches:
    """Match keypoints of a rectified pair along rows, refine with SAD, reject outliers.

    ORB-SLAM's scheme: each left keypoint takes the right keypoint of least descriptor
    distance on the Hamming scale (≤ ``max_hamming``) on its row — within 2·scale rows of
    the right keypoint, at an adjacent or equal octave, with disparity in [min, max]; the
    candidates come from the right keypoints sorted by row (compiled,
    :func:`~aeroinspect.features._kernels.stereo_row_pairs`; for binary descriptors
    :func:`~aeroinspect.features._kernels.stereo_row_nearest` compares them in the same
    pass), so only they are compared — then
    the SAD of an 11×11 window over ±``search`` px at the keypoint's octave gives a
    sub-pixel parabola fit. For keypoints above octave 0 a second SAD pass at full
    resolution, ±⌈scale⌉ px around that result, gives the sub-pixel disparity (an octave-k
    estimate is only good to ~0.3·1.2^k px). Matches whose SAD exceeds 2.1 × the median
    SAD are dropped.

    Unlike ORB-SLAM, whose SAD subtracts each window's centre pixel, the windows are
    compared less their means (zero-mean SAD) on levels smoothed by a Gaussian of σ
    ``prefilter`` px (0: none). On rendered dark vessel frames shifted by known
    sub-pixel disparities, with sensor noise σ 2 grey levels before enhancement, the share
    of disparities off by more than 1 px fell from 22.5 % (centre pixel) to 6.5 %
    (zero-mean) and 2.2 % (zero-mean, σ 1); without noise the median error fell from
    0.19 to 0.11 px. ``levels``: the two images' smoothed pyramids when the caller made
    them already (:class:`SmoothedPyramid` of these images with σ ``prefilter``).
    ``pool``: an executor whose thread refines half the matches meanwhile (the same
    result).
    """
    if left_image.shape != right_image.shape:
        raise ConfigError(
            f"stereo images differ in size: {left_image.shape} vs {right_image.shape}"
        )
    kinds = (np.int64, np.int64, np.float32, np.float64)
    empty = StereoMatches(*(np.zeros(0, t) for t in kinds))
    if len(left) == 0 or len(right) == 0:
        return empty
    lxy = np.ascontiguousarray(left.xy, np.float32)
    rxy = np.ascontiguousarray(right.xy, np.float32)
    where = (
        lxy[:, 0], lxy[:, 1], left.octave.astype(np.int64),
        rxy[:, 0], rxy[:, 1], right.scale.astype(np.float32), right.octave.astype(np.int64),
    )  # fmt: skip
    span = (np.float32(min_disparity), np.float32(max_disparity))
    words = _binary_words(left.descriptors, right.descriptors)
    if words is not None:  # binary: candidates and distances in one compiled pass
        (lx, ly, lo, rx, ry, rs, ro), (ld, rd) = where, words

        def nearest(part: slice) -> tuple[np.ndarray, np.ndarray]:
            return stereo_row_nearest(
                lx[part], ly[part], lo[part], ld[part], rx, ry, rs, ro, rd, *span
            )

        best, best_dist = _in_halves(nearest, len(lx), pool)
    else:
        pl, pr = stereo_row_pairs(*where, *span)
        dist = row_distances(left.descriptors[pl], right.descriptors[pr]).astype(np.float64)
        best, best_dist = nearest_per_row(pl, pr, dist, len(left))
    candidates = np.flatnonzero(best_dist <= max_hamming)
    if levels is None:
        levels_l = SmoothedPyramid(extractor, left_image, prefilter)
        levels_r = SmoothedPyramid(extractor, right_image, prefilter)
    else:
        levels_l, levels_r = levels
        for given, image in ((levels_l, left_image), (levels_r, right_image)):
            if given.image is not image or given.sigma != prefilter:
                raise ConfigError("stereo_match: levels made from other images or σ")

    needed = np.concatenate([[0], np.unique(left.octave[candidates])])
    smoothed = []
    for pyramid in (levels_l, levels_r):
        pyramid.prepare(needed)  # made here once, not lazily in two threads
        smoothed.append(pyramid.levels_for(needed))
    lx, ly = left.xy[candidates, 0], left.xy[candidates, 1]
    octave, rx = left.octave[candidates].astype(np.int64), right.xy[best[candidates], 0]
    scales = np.asarray(extractor.scales, np.float64)

    def refine(part: slice) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return stereo_refine(
            *smoothed, scales, lx[part], ly[part], octave[part], rx[part], half_window,
            search, float(min_disparity), float(max_disparity),
        )  # fmt: skip

    disp_a, cost_a, ok = _in_halves(refine, len(candidates), pool)
    if not ok.any():
        return empty
    li_a, ri_a = candidates[ok], best[candidates[ok]]
    disp_a, cost_a = disp_a[ok].astype(np.float32), cost_a[ok]
    inlier = cost_a <= 1.5 * 1.4 * np.median(cost_a)
    return StereoMatches(li_a[inlier], ri_a[inlier], disp_a[inlier], cost_a[inlier])
