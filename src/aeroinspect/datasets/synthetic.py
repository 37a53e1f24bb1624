"""Generated test scenes: a textured vessel-interior view, its dark version, a darkening video.

Everything is deterministic given ``seed``. These scenes stand in for real frames where
none are available (the demo, the benchmarks' synthetic case) until the simulator renders
the vessel itself.
"""

from collections.abc import Iterator

import cv2
import numpy as np


def _smooth_noise(rng: np.random.Generator, shape: tuple[int, int], cell: int) -> np.ndarray:
    h, w = shape
    coarse = rng.standard_normal((h // cell + 2, w // cell + 2)).astype(np.float32)
    return cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)


def inspection_scene(height: int = 480, width: int = 752, seed: int = 0) -> np.ndarray:
    """A well-lit ``(height, width) uint8`` view of riveted, welded, stained steel plates."""
    rng = np.random.default_rng(seed)
    shape = (height, width)
    plate = 120 + 18 * _smooth_noise(rng, shape, 96) + 8 * _smooth_noise(rng, shape, 24)
    brushed = cv2.blur(rng.standard_normal(shape).astype(np.float32), (31, 1))
    plate += 25 * brushed + 4 * rng.standard_normal(shape).astype(np.float32)
    rust = _smooth_noise(rng, shape, 48) > 1.1
    grain = 30 * _smooth_noise(rng, shape, 3)
    plate[rust] = 70 + grain[rust]
    seams_y = np.linspace(0, height, 4)[1:-1].astype(int)
    seams_x = np.linspace(0, width, 4)[1:-1].astype(int)
    for y in seams_y:
        plate[y - 6 : y + 6, :] = 165 + 20 * np.sin(np.arange(width) / 3.0)[None, :]
        for x in range(20, width, 40):
            cv2.circle(plate, (x, int(y) + 18), 7, 40, -1)
            cv2.circle(plate, (x, int(y) + 18), 4, 200, -1)
    for x in seams_x:
        plate[:, x - 5 : x + 5] = 60
    cv2.rectangle(plate, (int(0.62 * width), 0), (int(0.7 * width), height), 150, -1)
    shade = np.cos(np.linspace(-1.4, 1.4, int(0.7 * width) - int(0.62 * width)))
    plate[:, int(0.62 * width) : int(0.7 * width)] *= 0.5 + 0.8 * shade[None, :]
    return np.clip(plate, 0, 255).astype(np.uint8)


def dark_frame(
    scene: np.ndarray, light: float = 0.12, noise_sigma: float = 2.0, seed: int = 0
) -> np.ndarray:
    """``scene`` lit only by a spotlight below the camera (radial falloff), scaled by
    ``light`` and with Gaussian sensor noise of ``noise_sigma`` grey levels."""
    rng = np.random.default_rng(seed)
    h, w = scene.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    spot = np.exp(-(((xx - w / 2) / (0.6 * w)) ** 2 + ((yy - 0.8 * h) / (0.7 * h)) ** 2))
    lit = scene.astype(np.float32) * (light * (0.3 + spot))
    noisy = lit + rng.normal(0.0, noise_sigma, scene.shape).astype(np.float32)
    return np.clip(np.rint(noisy), 0, 255).astype(np.uint8)


def darkening_sequence(
    base: np.ndarray,
    frames: int = 300,
    start_mean: float = 100.0,
    end_mean: float = 20.0,
    noise_sigma: float = 2.0,
    seed: int = 0,
) -> Iterator[np.ndarray]:
    """``frames`` copies of ``base`` whose mean brightness drifts linearly from ``start_mean``
    to ``end_mean``, each with fresh Gaussian noise of ``noise_sigma``; ``(H, W) uint8``."""
    rng = np.random.default_rng(seed)
    base_f = base.astype(np.float32)
    scale = 1.0 / float(base_f.mean())
    for target in np.linspace(start_mean, end_mean, frames):
        noise = rng.normal(0.0, noise_sigma, base.shape).astype(np.float32)
        yield np.clip(np.rint(base_f * (target * scale) + noise), 0, 255).astype(np.uint8)


def checkerboard_view(
    K: np.ndarray,
    distortion: np.ndarray,
    size: tuple[int, int],
    rvec: np.ndarray,
    tvec: np.ndarray,
    inner: tuple[int, int] = (9, 6),
    square: float = 0.03,
    supersample: int = 2,
) -> np.ndarray:
    """A grey ``(H, W)`` image of a checkerboard with ``inner`` = (cols, rows) inner corners
    and ``square`` m squares, seen by a camera with intrinsics ``K`` and OpenCV
    ``distortion``, board pose (``rvec``, ``tvec``) in the camera frame. Rendered by casting
    each (super-sampled) pixel's undistorted ray onto the board plane."""
    w, h = size
    s = supersample
    u, v = np.meshgrid((np.arange(w * s) + 0.5) / s - 0.5, (np.arange(h * s) + 0.5) / s - 0.5)
    pixels = np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float64).reshape(-1, 1, 2)
    rays = cv2.undistortPoints(pixels, K, distortion).reshape(-1, 2)
    R, _ = cv2.Rodrigues(np.asarray(rvec, np.float64))
    t = np.asarray(tvec, np.float64).reshape(3)
    d = np.column_stack([rays, np.ones(len(rays))])  # ray directions in the camera frame
    normal, origin = R[:, 2], t  # board plane z = 0 in board coordinates
    depth = (normal @ origin) / (d @ normal)
    points = d * depth[:, None] - origin
    local = points @ R  # into board coordinates (R orthonormal)
    cols, rows = inner
    bx, by = local[:, 0] / square + 1.0, local[:, 1] / square + 1.0
    inside = (depth > 0) & (bx >= 0) & (bx < cols + 1) & (by >= 0) & (by < rows + 1)
    checker = (np.floor(bx).astype(np.int64) + np.floor(by).astype(np.int64)) % 2 == 0
    value = np.where(inside, np.where(checker, 30.0, 225.0), 140.0)
    image = value.reshape(h * s, w * s)
    image = cv2.resize(image, (w, h), interpolation=cv2.INTER_AREA)
    return np.clip(np.rint(image), 0, 255).astype(np.uint8)
