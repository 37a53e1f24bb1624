"""An ORB-SLAM-style ORB extractor with fixed or contrast-adaptive FAST thresholds.

Per pyramid level (8 levels, scale 1.2, a geometric per-level budget):

1. FAST at θ_ini, with non-maximum suppression, over the level less an ``edge_threshold``
   border (19 px, ORB-SLAM3's). That region is divided into cells of about ``cell_size``
   px; running FAST over the whole region evaluates every pixel of every cell, which is
   what ORB-SLAM's 3 px cell overlap exists for.
2. FAST at θ_min in the cells where step 1 found nothing. It runs on a copy of the level
   blanked more than 4 px away from those cells, which gives exactly the corners a
   masked whole-level run would, at a fraction of its cost (OpenCV's masked FAST scores
   the whole level and filters afterwards, and at a low threshold most of the level's
   pixels need scoring).
3. Quadtree distribution down to the level's budget, strongest corner per node
   (:mod:`aeroinspect.features.quadtree`).
4. Orientation by intensity centroid over a radius-15 disc.

Descriptors are OpenCV's rBRIEF: ``cv2.ORB.compute`` of a one-level ORB on each of our
pyramid levels, with the angles set here. OpenCV uses the same 256-pair pattern and the
same 7×7, σ = 2 smoothing of each level as ORB-SLAM; computing level by level gives the
same bytes as one call on the full image, which would rebuild the pyramid.
"""

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import cv2
import numpy as np

from aeroinspect.enhance import check_image, contrast, histogram, to_grey
from aeroinspect.errors import ConfigError
from aeroinspect.features._kernels import (
    blank_outside,
    centroid_angles,
    disc_half_widths,
    empty_cells,
    fast_scores,
    in_flagged_cells,
)
from aeroinspect.features.quadtree import distribute_points
from aeroinspect.features.thresholds import POLICIES, fast_thresholds, noise_sigma

PATCH_SIZE = 31
HALF_PATCH = 15
FAST_REACH = 4  # a FAST score reads 3 px around its pixel, suppression 1 px further


@dataclass(frozen=True)
class ORBConfig:
    """Extractor settings. ``threshold``: ``fixed`` (ini/min) or ``adaptive`` (Eq. 5.18–5.19).

    ``noise_factor`` k: the adaptive thresholds never fall below (4k·σ̂, k·σ̂), σ̂ the noise
    estimate of the image being processed (see :mod:`aeroinspect.features.thresholds`; 0: off, the
    thesis' formulas exactly). The fixed policy ignores it.

    ``edge_threshold``: keypoints keep this many px from each level's border (ORB-SLAM3's
    EDGE_THRESHOLD, 19: FAST runs from 16 px in and reads 3 px around); at least 16, so
    that the orientation disc and the descriptor patch lie inside the level.

    ``threads`` > 1 processes pyramid levels concurrently (OpenCV and the kernels release
    the GIL); results are identical to ``threads=1``.
    """

    n_features: int = 1000
    scale_factor: float = 1.2
    n_levels: int = 8
    cell_size: int = 30
    edge_threshold: int = 19
    threshold: str = "fixed"
    ini_threshold: int = 20
    min_threshold: int = 7
    omega: float = 128.0
    noise_factor: float = 1.0
    threads: int = 1

    def __post_init__(self) -> None:
        if self.threshold not in POLICIES:
            raise ConfigError(f"threshold must be one of {POLICIES}, got {self.threshold!r}")
        if self.n_features < 1 or self.n_levels < 1 or self.cell_size < 8:
            raise ConfigError("n_features and n_levels must be >= 1 and cell_size >= 8")
        if self.edge_threshold < HALF_PATCH + 1:
            raise ConfigError(
                f"edge_threshold must be >= {HALF_PATCH + 1}, got {self.edge_threshold}"
            )
        if self.threads < 1:
            raise ConfigError(f"threads must be >= 1, got {self.threads}")
        if self.noise_factor < 0:
            raise ConfigError(f"noise_factor must be >= 0, got {self.noise_factor}")
        if self.scale_factor <= 1.0:
            raise ConfigError(f"scale_factor must be > 1, got {self.scale_factor}")

    def level_budgets(self) -> list[int]:
        """ORB-SLAM's per-level feature budget: a geometric series summing to n_features."""
        f = 1.0 / self.scale_factor
        per = self.n_features * (1 - f) / (1 - f**self.n_levels)
        budgets = [round(per * f**i) for i in range(self.n_levels - 1)]
        return [*budgets, max(self.n_features - sum(budgets), 0)]


@dataclass(frozen=True)
class Features:
    """Keypoints in level-0 pixel coordinates and their 256-bit descriptors.

    xy ``(N, 2) float32``; octave ``(N,) int32``; scale, angle (degrees, image axes),
    response ``(N,) float32``; descriptors ``(N, 32) uint8``; second_pass ``(N,) bool``
    (found at θ_min in a cell θ_ini left empty); thresholds (θ_ini, θ_min);
    second_pass_cells: how many cells, over all levels, θ_ini left empty.
    """

    xy: np.ndarray
    octave: np.ndarray
    scale: np.ndarray
    angle: np.ndarray
    response: np.ndarray
    descriptors: np.ndarray
    second_pass: np.ndarray
    thresholds: tuple[int, int]
    second_pass_cells: int

    def __len__(self) -> int:
        return len(self.xy)

    def keypoints(self) -> list[cv2.KeyPoint]:
        """As ``cv2.KeyPoint`` objects (for drawing, or OpenCV calls)."""
        return [
            cv2.KeyPoint(float(x), float(y), PATCH_SIZE * float(s), float(a), float(r), int(o))
            for (x, y), s, a, r, o in zip(
                self.xy, self.scale, self.angle, self.response, self.octave, strict=True
            )
        ]


UMAX = disc_half_widths(HALF_PATCH)


def _fast(image: np.ndarray, threshold: int) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's SIMD FAST-9 with non-maximum suppression: positions ``(N, 2) int32`` and
    FAST scores ``(N,) int32`` (row order)."""
    kps = cv2.FastFeatureDetector_create(threshold, True).detect(image)
    if not kps:
        return np.zeros((0, 2), np.int32), np.zeros(0, np.int32)
    xy = np.asarray(cv2.KeyPoint_convert(kps), np.float32).reshape(-1, 2).astype(np.int32)
    return xy, fast_scores(image, xy[:, 0], xy[:, 1])


def two_pass_corners(
    image: np.ndarray, ini: int, low: int, nx: int, ny: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """FAST corners (after suppression) at ``ini`` over the image plus those at ``low`` in
    the cells of an nx × ny grid (cell of (x, y): ⌊y·ny/h⌋, ⌊x·nx/w⌋) that held none
    (see the module notes). Returns xs, ys ``(N,) int32`` (the first pass's corners, then
    the second's, each in row order), their FAST scores, the second-pass flags and the
    number of empty cells."""
    h, w = image.shape
    first, first_score = _fast(image, ini)
    empty = empty_cells(first, nx, ny, w, h)
    n_empty = int(empty.sum())
    if n_empty == 0:
        second, second_score = first[:0], first_score[:0]
    else:
        # every pixel farther than FAST_REACH px from those cells blanked: FAST's score of
        # a pixel reads its radius-3 circle and suppression its 8 neighbours, so the
        # cells' corners come out as from the original, and the blank costs FAST little
        blanked = image if n_empty == nx * ny else blank_outside(image, empty, FAST_REACH)
        second, second_score = _fast(blanked, low)
        keep = in_flagged_cells(second, second_score, empty, w, h, ini)  # FAST: score ≥ low
        second, second_score = second[keep], second_score[keep]
    xy = np.concatenate([first, second])
    is_second = np.arange(len(xy)) >= len(first)
    return (
        np.ascontiguousarray(xy[:, 0]),
        np.ascontiguousarray(xy[:, 1]),
        np.concatenate([first_score, second_score]),
        is_second,
        n_empty,
    )


@dataclass(frozen=True)
class _Level:
    xy: np.ndarray
    response: np.ndarray
    angle: np.ndarray
    second: np.ndarray
    empty_cells: int


class ORBExtractor:
    """Stateless apart from its settings and OpenCV objects; reuse one per camera."""

    def __init__(self, config: ORBConfig = ORBConfig()) -> None:
        self.config = config
        self.budgets = config.level_budgets()
        self.scales = config.scale_factor ** np.arange(config.n_levels)
        self._orb = cv2.ORB_create(  # describes one pyramid level per call
            nfeatures=config.n_features, nlevels=1, edgeThreshold=3, patchSize=PATCH_SIZE
        )
        self._pool = ThreadPoolExecutor(config.threads) if config.threads > 1 else None

    def pyramid(self, grey: np.ndarray) -> list[np.ndarray]:
        """Levels 0..n−1, each resized from the previous one as OpenCV's ORB does."""
        h, w = grey.shape
        levels = [grey]
        for s in self.scales[1:]:
            size = (round(w / s), round(h / s))
            levels.append(cv2.resize(levels[-1], size, interpolation=cv2.INTER_LINEAR_EXACT))
        return levels

    @staticmethod
    def _keypoints(lv: "_Level", ids: range | None) -> list[cv2.KeyPoint]:
        """One level's keypoints as ``cv2.KeyPoint`` (level pixels), with ``class_id``s if
        given (building them with ``map`` is the cheapest way OpenCV's binding offers)."""
        n = len(lv.xy)
        args = [lv.xy[:, 0].tolist(), lv.xy[:, 1].tolist(), [float(PATCH_SIZE)] * n]
        args.append(lv.angle.tolist())
        if ids is not None:
            args += [[0.0] * n, [0] * n, ids]
        return list(map(cv2.KeyPoint, *args))

    def _level(self, image: np.ndarray, budget: int, ini: int, low: int) -> _Level:
        h, w = image.shape
        inset = self.config.edge_threshold - 3  # FAST skips 3 more px of the region's edge
        region = image[inset : h - inset, inset : w - inset]
        rh, rw = region.shape
        if rh < 7 or rw < 7:  # no pixel ≥ edge_threshold px from the border
            none = np.zeros(0, np.int32)
            return _Level(none.reshape(0, 2), none, none.astype(np.float32), none.astype(bool), 0)
        cell = self.config.cell_size
        nx, ny = max(1, round(rw / cell)), max(1, round(rh / cell))
        xs, ys, response, second, empty = two_pass_corners(region, ini, low, nx, ny)
        keep = distribute_points(xs, ys, response, rw, rh, budget)
        xs, ys = xs[keep] + inset, ys[keep] + inset
        angle = centroid_angles(image, 0, xs, ys, UMAX)
        return _Level(np.column_stack([xs, ys]), response[keep], angle, second[keep], empty)

    def extract(
        self,
        image: np.ndarray,
        contrast_value: float | None = None,
        pyramid: list[np.ndarray] | None = None,
    ) -> Features:
        """Keypoints and descriptors of an ``(H, W)`` or ``(H, W, 3)`` uint8 image.

        ``contrast_value``: λ for the adaptive policy when the caller already has it (the
        AFE enhancer computes it); otherwise λ of ``image`` itself. ``pyramid``: the
        image's :meth:`pyramid` when the caller made it already (grey images only).
        """
        grey = to_grey(check_image(image))
        lam = contrast_value
        if lam is None:  # only the adaptive policy reads it
            lam = contrast(histogram(grey)) if self.config.threshold == "adaptive" else 0.0
        cfg = self.config
        adaptive = cfg.threshold == "adaptive" and cfg.noise_factor > 0
        noise = noise_sigma(grey) if adaptive else 0.0
        ini, low = fast_thresholds(
            cfg.threshold, lam, (cfg.ini_threshold, cfg.min_threshold), cfg.omega, noise,
            cfg.noise_factor,
        )  # fmt: skip
        if pyramid is None:
            pyramid = self.pyramid(grey)
        elif pyramid[0] is not image or grey is not image:
            raise ValueError("extract: the pyramid given is not this grey image's")
        work = zip(pyramid, self.budgets, strict=True)
        if self._pool is None:
            levels = [self._level(level, budget, ini, low) for level, budget in work]
        else:
            levels = list(self._pool.map(lambda job: self._level(*job, ini, low), work))
        octave = np.concatenate([np.full(len(lv.xy), i, np.int32) for i, lv in enumerate(levels)])
        scale = self.scales[octave].astype(np.float32)
        xy = np.concatenate([lv.xy for lv in levels]).astype(np.float32) * scale[:, None]
        angle = np.concatenate([lv.angle for lv in levels])
        idx, desc = [], []
        base = 0
        for lv, level in zip(levels, pyramid, strict=True):
            n = len(lv.xy)
            kps = self._keypoints(lv, None)
            kps_out, d = self._orb.compute(level, kps)
            if len(kps_out) != n:  # compute dropped some: find which, by their ids
                kps_out, d = self._orb.compute(level, self._keypoints(lv, range(n)))
                kept = np.fromiter((k.class_id for k in kps_out), np.int64, len(kps_out))
            else:  # OpenCV keeps the order of one level's keypoints
                kept = np.arange(n)
            if d is not None and len(kps_out):
                idx.append(base + kept)
                desc.append(d)
            base += n
        idx = np.concatenate(idx) if idx else np.zeros(0, np.int64)
        return Features(
            xy=xy[idx],
            octave=octave[idx],
            scale=scale[idx],
            angle=angle[idx],
            response=np.concatenate([lv.response for lv in levels]).astype(np.float32)[idx],
            descriptors=np.concatenate(desc) if desc else np.zeros((0, 32), np.uint8),
            second_pass=np.concatenate([lv.second for lv in levels])[idx],
            thresholds=(ini, low),
            second_pass_cells=sum(lv.empty_cells for lv in levels),
        )


def extract_orb(
    image: np.ndarray, config: ORBConfig = ORBConfig(), contrast_value: float | None = None
) -> Features:
    """One-shot :meth:`ORBExtractor.extract` (build an extractor once for video)."""
    return ORBExtractor(config).extract(image, contrast_value)
