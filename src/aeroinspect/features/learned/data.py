"""Training images the project makes itself (a checkpoint trained on them may ship): the
synthetic shapes (polygons, stars, checkerboards, lines, ellipses on smooth noise) whose
corners are known, on which a teacher can be trained without outside weights, and
dead-leaves images. Views of the simulated vessel, the third kind, come from
:func:`aeroinspect.sim.views.vessel_views` (the simulator sits above this branch)."""

import cv2
import numpy as np


def _background(rng: np.random.Generator, h: int, w: int) -> np.ndarray:
    low, span = rng.uniform(0, 160), rng.uniform(30, 95)
    small = rng.uniform(low, low + span, (max(h // 48, 2), max(w // 48, 2))).astype(np.float32)
    base = cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)
    base += rng.normal(0, 6, (h, w)).astype(np.float32)
    return cv2.GaussianBlur(base, (0, 0), 2.0)


def _contrasting(rng: np.random.Generator, under: float) -> float:
    """A grey level at least 40 away from ``under``."""
    for _ in range(20):
        value = float(rng.uniform(0, 255))
        if abs(value - under) >= 40:
            return value
    return 255.0 - under


def _polygon(rng, image, corners, w, h) -> None:
    n = int(rng.integers(3, 7))
    centre = rng.uniform((0.15 * w, 0.15 * h), (0.85 * w, 0.85 * h))
    radius = rng.uniform(0.08, 0.25) * min(w, h)
    angles = rng.uniform(0, 2 * np.pi) + (np.arange(n) + rng.uniform(-0.3, 0.3, n)) * 2 * np.pi / n
    pts = centre + radius * rng.uniform(0.6, 1.0, (n, 1)) * np.c_[np.cos(angles), np.sin(angles)]
    colour = _contrasting(rng, float(image[int(centre[1]), int(centre[0])]))
    cv2.fillPoly(image, [np.rint(pts).astype(np.int32)], colour, cv2.LINE_8)
    corners.extend(pts)


def _star(rng, image, corners, w, h) -> None:
    n = int(rng.integers(3, 6))
    centre = rng.uniform((0.2 * w, 0.2 * h), (0.8 * w, 0.8 * h))
    radius = rng.uniform(0.1, 0.25) * min(w, h)
    angles = rng.uniform(0, 2 * np.pi) + np.arange(n) * 2 * np.pi / n
    tips = centre + radius * np.c_[np.cos(angles), np.sin(angles)]
    colour = _contrasting(rng, float(image[int(centre[1]), int(centre[0])]))
    for tip in tips:
        cv2.line(image, tuple(np.rint(centre).astype(int)), tuple(np.rint(tip).astype(int)),
                 colour, int(rng.integers(2, 4)))  # fmt: skip
    corners.extend(tips)
    corners.append(centre)


def _checkerboard(rng, image, corners, w, h) -> None:
    rows, cols = int(rng.integers(3, 6)), int(rng.integers(3, 6))
    step = rng.uniform(0.06, 0.12) * min(w, h)
    grid = np.stack(np.meshgrid(np.arange(cols + 1), np.arange(rows + 1)), -1).reshape(-1, 2)
    square = (grid * step).astype(np.float32)
    shift = rng.uniform(0.05, 0.3) * np.array([w, h])
    jitter = rng.uniform(-0.15, 0.15, (4, 2)) * min(w, h)
    src = np.float32([[0, 0], [cols * step, 0], [cols * step, rows * step], [0, rows * step]])
    dst = (src + shift + jitter).astype(np.float32)
    H = cv2.getPerspectiveTransform(src, dst)
    dark, light = sorted([float(rng.uniform(0, 255)), float(rng.uniform(0, 255))])
    if light - dark < 50:
        dark, light = max(light - 120, 0.0), min(dark + 120, 255.0)
    for r in range(rows):
        for c in range(cols):
            cell = np.float32([[c, r], [c + 1, r], [c + 1, r + 1], [c, r + 1]]) * step
            quad = cv2.perspectiveTransform(cell[None], H)[0]
            cv2.fillPoly(image, [np.rint(quad).astype(np.int32)], dark if (r + c) % 2 else light)
    pts = cv2.perspectiveTransform(square[None], H)[0]
    corners.extend(pts)


def _lines(rng, image, corners, w, h) -> None:
    for _ in range(int(rng.integers(1, 4))):
        a = rng.uniform((0, 0), (w, h))
        b = rng.uniform((0, 0), (w, h))
        if np.linalg.norm(a - b) < 0.2 * min(w, h):
            continue
        colour = _contrasting(rng, float(image[min(int(a[1]), h - 1), min(int(a[0]), w - 1)]))
        cv2.line(image, tuple(np.rint(a).astype(int)), tuple(np.rint(b).astype(int)),
                 colour, int(rng.integers(2, 4)))  # fmt: skip
        corners.extend([a, b])


def _ellipse(rng, image, corners, w, h) -> None:
    centre = rng.uniform((0.1 * w, 0.1 * h), (0.9 * w, 0.9 * h))
    axes = rng.uniform(0.04, 0.15, 2) * min(w, h)
    colour = _contrasting(rng, float(image[int(centre[1]), int(centre[0])]))
    cv2.ellipse(image, tuple(np.rint(centre).astype(int)), tuple(np.rint(axes).astype(int)),
                float(rng.uniform(0, 180)), 0, 360, colour, -1)  # fmt: skip


_SHAPES = (_polygon, _star, _checkerboard, _lines, _ellipse)


def synthetic_shapes(
    seed: int = 0, size: tuple[int, int] = (320, 240)
) -> tuple[np.ndarray, np.ndarray]:
    """One image of synthetic shapes and its ground-truth corners: ``(H, W) uint8`` and
    ``(N, 2) float32`` xy (corners inside the image only). Ellipses add texture without
    corners, as in MagicPoint's set; a corner hidden by a later shape is dropped."""
    rng = np.random.default_rng(seed)
    w, h = size
    image = _background(rng, h, w)
    corners: list[np.ndarray] = []
    for _ in range(int(rng.integers(1, 4))):
        drawn = np.array(image)
        before = len(corners)
        rng.choice(_SHAPES)(rng, image, corners, w, h)
        changed = np.abs(image - drawn) > 1
        kept = [p for p in corners[:before] if not _covered(changed, p)]
        corners[:before] = kept
    image = cv2.GaussianBlur(image, (0, 0), float(rng.uniform(0.5, 1.2)))
    image += rng.normal(0, float(rng.uniform(0, 5)), image.shape).astype(np.float32)
    xy = np.array(corners, np.float32).reshape(-1, 2)
    ok = (xy[:, 0] >= 2) & (xy[:, 0] <= w - 3) & (xy[:, 1] >= 2) & (xy[:, 1] <= h - 3)
    return np.clip(image, 0, 255).astype(np.uint8), xy[ok]


def _covered(changed: np.ndarray, p: np.ndarray) -> bool:
    h, w = changed.shape
    x, y = int(round(p[0])), int(round(p[1]))
    return (
        0 <= x < w
        and 0 <= y < h
        and bool(changed[max(y - 1, 0) : y + 2, max(x - 1, 0) : x + 2].all())
    )


def _leaf_texture(rng: np.random.Generator, h: int, w: int, mean: float) -> np.ndarray:
    """The surface of one leaf: flat, a linear ramp, stripes or smooth noise about
    ``mean`` grey."""
    kind = int(rng.integers(0, 4))
    if kind == 0:
        return np.full((h, w), mean, np.float32)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    a = rng.uniform(0, np.pi)
    along = xs * np.cos(a) + ys * np.sin(a)
    if kind == 1:
        return (mean + rng.uniform(-1.5, 1.5) * (along - along.mean())).astype(np.float32)
    if kind == 2:
        period = rng.uniform(4, 24)
        amp = rng.uniform(15, 60)
        return (mean + amp * np.sign(np.sin(2 * np.pi * along / period))).astype(np.float32)
    small = rng.normal(0, rng.uniform(10, 40), (max(h // 6, 2), max(w // 6, 2)))
    return (mean + cv2.resize(small.astype(np.float32), (w, h))).astype(np.float32)


def _leaf_mask(rng: np.random.Generator, shape: tuple[int, int], c, r: float) -> np.ndarray:
    """A disk, an ellipse, a rotated square or a random polygon of radius ``r`` about
    ``c`` in a ``shape`` window, as a bool mask."""
    mask = np.zeros(shape, np.uint8)
    centre = (int(round(c[0])), int(round(c[1])))
    kind = int(rng.integers(0, 4))
    if kind == 0:
        cv2.circle(mask, centre, int(round(r)), 1, -1)
    elif kind == 1:
        axes = (int(round(r)), int(round(r * rng.uniform(0.3, 1.0))))
        cv2.ellipse(mask, centre, axes, float(rng.uniform(0, 180)), 0, 360, 1, -1)
    else:
        n = 4 if kind == 2 else int(rng.integers(3, 7))
        steps = np.arange(n) if kind == 2 else np.arange(n) + rng.uniform(-0.3, 0.3, n)
        angles = rng.uniform(0, 2 * np.pi) + steps * 2 * np.pi / n
        radii = r if kind == 2 else r * rng.uniform(0.5, 1.0, n)
        pts = np.c_[c[0] + radii * np.cos(angles), c[1] + radii * np.sin(angles)]
        cv2.fillPoly(mask, [np.rint(pts).astype(np.int32)], 1)
    return mask.astype(bool)


def dead_leaves(seed: int = 0, size: tuple[int, int] = (320, 240)) -> np.ndarray:
    """One grey ``(H, W) uint8`` dead-leaves image: random disks, ellipses, squares and
    polygons with a power-law size law (radius density ∝ r⁻³, the scale invariance of
    natural images), each flat, ramped, striped or smoothly textured, laid front to back
    (each leaf shows only where no nearer leaf lies) until the image is covered; then a
    slight blur and sensor noise. Occlusion junctions and corners appear at every scale,
    so these look more like real scenes than the shapes do, and the project makes them
    itself."""
    rng = np.random.default_rng(seed)
    w, h = size
    image = np.zeros((h, w), np.float32)
    covered = np.zeros((h, w), bool)
    r_min, r_max = float(rng.uniform(5, 14)), float(rng.uniform(0.25, 0.6)) * min(w, h)
    tone, spread = float(rng.uniform(40, 215)), float(rng.uniform(30, 110))
    for leaf in range(5000):
        u = rng.random()  # inverse CDF of p(r) ∝ r⁻³ on [r_min, r_max]
        r = (r_min**-2 - u * (r_min**-2 - r_max**-2)) ** -0.5
        cx, cy = rng.uniform(-r, w + r), rng.uniform(-r, h + r)
        x0, y0 = int(max(cx - 1.5 * r, 0)), int(max(cy - 1.5 * r, 0))
        x1, y1 = int(min(cx + 1.5 * r + 1, w)), int(min(cy + 1.5 * r + 1, h))
        if x1 <= x0 or y1 <= y0:
            continue
        on = _leaf_mask(rng, (y1 - y0, x1 - x0), (cx - x0, cy - y0), r)
        on &= ~covered[y0:y1, x0:x1]
        if not on.any():
            continue
        texture = _leaf_texture(rng, y1 - y0, x1 - x0, float(rng.normal(tone, spread)))
        image[y0:y1, x0:x1][on] = texture[on]
        covered[y0:y1, x0:x1] |= on
        if leaf % 64 == 0 and covered.all():
            break
    image[~covered] = tone
    image = cv2.GaussianBlur(image, (0, 0), float(rng.uniform(0.5, 1.2)))
    image += rng.normal(0, float(rng.uniform(0, 4)), image.shape).astype(np.float32)
    return np.clip(image, 0, 255).astype(np.uint8)
