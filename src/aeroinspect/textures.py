"""Procedural textures: steel plates with weld seams, rivets and stains; painted pipes and
bars; and the four corrosion classes of the thesis (SPEC.md §5). Below both branches that
use them — the simulator's vessel (:mod:`aeroinspect.sim.world`) and the detector's
synthetic dataset (:mod:`aeroinspect.detect.synth`) — so that neither imports the other."""

import cv2
import numpy as np

CORROSION_CLASSES = ("nubby", "bar", "fastener", "exfoliation")


def _noise(rng: np.random.Generator, size: int | tuple[int, int], cell: int) -> np.ndarray:
    """Smooth Gaussian noise of ``size`` (a side, or (height, width)), one draw a ``cell``."""
    h, w = (size, size) if isinstance(size, int) else size
    coarse = rng.standard_normal((h // cell + 2, w // cell + 2)).astype(np.float32)
    return cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)


def _tint(grey: np.ndarray, rgb: tuple[float, float, float]) -> np.ndarray:
    g = grey.astype(np.float32)[..., None] / 255.0
    return np.clip(g * np.asarray(rgb, np.float32) * 255.0, 0, 255).astype(np.uint8)


def plate_texture(
    seed: int, size: int | tuple[int, int] = 1024, contrast: float = 1.0
) -> np.ndarray:
    """``(height, width, 3) uint8`` RGB (``size``: a side, or (height, width)): steel plate
    with isotropic mottling, stains, pits, scratches, a weld seam grid and rows of rivets
    (structure at every scale, and none of it along one direction only, so that corners
    are well defined). Pits, scratches and seams keep their density (per 1024² pixels, a
    seam every 256 px) at any size. ``contrast`` scales every grey level's distance from
    the mean (below 1: a smoother, low-texture plate)."""
    h, w = (size, size) if isinstance(size, int) else size
    rng = np.random.default_rng(seed)
    grey = 125 + 22 * _noise(rng, (h, w), 128) + 14 * _noise(rng, (h, w), 32)
    grey += 8 * _noise(rng, (h, w), 6)
    stains = _noise(rng, (h, w), 64)
    grey[stains > 1.0] -= 35 + 15 * _noise(rng, (h, w), 4)[stains > 1.0]
    area = h * w / 1024**2
    for _ in range(round(400 * area)):  # pits and spots
        c = (int(rng.integers(0, w)), int(rng.integers(0, h)))
        cv2.circle(grey, c, int(rng.integers(1, 5)), float(rng.uniform(40, 210)), -1)
    for _ in range(round(80 * area)):  # scratches in every direction
        x, y = int(rng.integers(0, w)), int(rng.integers(0, h))
        angle, length = rng.uniform(0, np.pi), int(rng.integers(15, 90))
        end = (int(x + length * np.cos(angle)), int(y + length * np.sin(angle)))
        cv2.line(grey, (x, y), end, float(rng.uniform(70, 200)), 1)
    step = 256
    bead = 150 + 30 * np.sin(np.arange(w) / 2.5)
    for k in range(step // 2, max(h, w), step):  # weld seams, rivet rows beside the rows
        if k < h:
            grey[k - 5 : k + 5, :] = bead[None, :]
        if k < w:
            grey[:, k - 5 : k + 5] = np.minimum(grey[:, k - 5 : k + 5], 80)
        if k < h:
            for j in range(12, w, 36):
                cv2.circle(grey, (j, k + 20), 7, 45, -1)
                cv2.circle(grey, (j, k + 20), 4, 205, -1)
    if contrast != 1.0:
        grey = grey.mean() + contrast * (grey - grey.mean())
    return _tint(np.clip(grey, 0, 255), (0.92, 0.95, 1.0))


def paint_texture(seed: int, size: int = 512, rgb=(0.55, 0.6, 0.5)) -> np.ndarray:
    """``(size, size, 3) uint8``: worn paint with scratches and drips, for pipes and bars."""
    rng = np.random.default_rng(seed)
    grey = 150 + 25 * _noise(rng, size, 64) + 12 * _noise(rng, size, 8)
    for _ in range(60):
        x, y = rng.integers(0, size, 2)
        length = int(rng.integers(10, 80))
        angle = rng.uniform(0, np.pi)
        end = (int(x + length * np.cos(angle)), int(y + length * np.sin(angle)))
        cv2.line(grey, (int(x), int(y)), end, float(rng.uniform(60, 220)), int(rng.integers(1, 4)))
    for _ in range(25):
        x = int(rng.integers(0, size))
        y = int(rng.integers(0, size))
        cv2.ellipse(grey, (x, y), (int(rng.integers(3, 10)), int(rng.integers(15, 60))), 0, 0, 360,
                    float(rng.uniform(50, 110)), -1)  # fmt: skip
    return _tint(np.clip(grey, 0, 255), rgb)


def corrosion_texture(kind: str, seed: int, size: int = 256) -> np.ndarray:
    """``(size, size, 3) uint8`` RGB of one corrosion class on its patch (the patch is the
    box it is mapped onto; ``bar`` patches are elongated, the others roughly square)."""
    if kind not in CORROSION_CLASSES:
        raise ValueError(f"unknown corrosion class {kind!r}")
    rng = np.random.default_rng(seed)
    rust = np.zeros((size, size, 3), np.float32)
    base = 0.5 + 0.25 * _noise(rng, size, 16) + 0.15 * _noise(rng, size, 3)
    colour = np.array([0.62, 0.3, 0.12], np.float32)  # RGB rust
    rust[:] = np.clip(base, 0.05, 1.0)[..., None] * colour * 255
    if kind == "nubby":
        for _ in range(40):
            c = rng.integers(0, size, 2)
            r = int(rng.integers(4, 14))
            shade = float(rng.uniform(0.3, 1.2))
            cv2.circle(rust, (int(c[0]), int(c[1])), r, (colour * 255 * shade).tolist(), -1)
            cv2.circle(rust, (int(c[0] - r // 3), int(c[1] - r // 3)), max(1, r // 3),
                       (colour * 255 * 1.4).tolist(), -1)  # fmt: skip
    elif kind == "bar":
        for y in range(0, size, 12):
            y0, y1 = y + int(rng.integers(-3, 4)), y + int(rng.integers(-3, 4))
            shade = (colour * 255 * float(rng.uniform(0.3, 1.3))).tolist()
            cv2.line(rust, (0, y0), (size, y1), shade, int(rng.integers(2, 6)))
    elif kind == "fastener":
        for y in range(size // 6, size, size // 3):
            for x in range(size // 6, size, size // 3):
                cv2.circle(rust, (x, y), size // 10, (90, 80, 70), -1)
                cv2.circle(rust, (x, y), size // 10, (colour * 255 * 0.5).tolist(), 3)
                cv2.circle(rust, (x, y), size // 20, (colour * 255 * 1.3).tolist(), -1)
    else:  # exfoliation: flaking layers with bright cracked edges
        for _ in range(30):
            pts = rng.integers(0, size, (5, 2)).astype(np.int32)
            hull = cv2.convexHull(pts)
            cv2.fillPoly(rust, [hull], (colour * 255 * float(rng.uniform(0.4, 1.1))).tolist())
            cv2.polylines(rust, [hull], True, (200, 170, 140), 1)
    return np.clip(rust, 0, 255).astype(np.uint8)


def png(image: np.ndarray) -> bytes:
    """PNG bytes of an RGB image (MuJoCo assets)."""
    ok, buf = cv2.imencode(".png", cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()
