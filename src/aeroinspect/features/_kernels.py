"""Numba kernels for the per-keypoint loops: FAST-9 corner scores and the intensity-centroid
orientation. Reading ``KeyPoint.response`` from Python objects costs more than recomputing
the score here, and the orientation needs a loop over a disc per keypoint."""

import numba as nb
import numpy as np

# Bresenham circle of radius 3, in order around the circle: (dx, dy).
CIRCLE = np.array(
    [(0, -3), (1, -3), (2, -2), (3, -1), (3, 0), (3, 1), (2, 2), (1, 3),
     (0, 3), (-1, 3), (-2, 2), (-3, 1), (-3, 0), (-3, -1), (-2, -2), (-1, -3)],
    dtype=np.int64,
)  # fmt: skip
ARC = 9


@nb.njit(cache=True, inline="always")
def _arc_score(d: np.ndarray, m: np.ndarray) -> int:
    """max over the 16 arcs of 9 of (min over the arc of d) − 1, for d and −d; ``m`` scratch.

    The segment test at t asks for 9 contiguous circle pixels all brighter than p + t (or
    all darker than p − t); this is the largest such t. Arc minima by doubling: 2, 4, 8, 9.
    """
    best = -1
    for sign in (1, -1):
        for k in range(16):
            m[k] = min(sign * d[k], sign * d[(k + 1) & 15])
        for k in range(16):
            m[16 + k] = min(m[k], m[(k + 2) & 15])
        for k in range(16):
            v = min(min(m[16 + k], m[16 + ((k + 4) & 15)]), sign * d[(k + 8) & 15])
            best = max(best, v - 1)
    return best


@nb.njit(cache=True, inline="always")
def _has_run9(bits: int) -> bool:
    """Whether the 16-bit circular mask ``bits`` holds 9 contiguous set bits."""
    r = bits | (bits << 16)
    r2 = r & (r >> 1)
    r4 = r2 & (r2 >> 2)
    r8 = r4 & (r4 >> 4)
    return (r8 & (r >> 8)) != 0


@nb.njit(cache=True, inline="always")
def _pixel_score(
    flat: np.ndarray, i: int, offsets: np.ndarray, t: int, d: np.ndarray, m: np.ndarray
) -> int:
    """FAST score of flat pixel ``i`` if it passes the segment test at ``t``, else −1."""
    p = np.int32(flat[i])
    brighter = 0
    darker = 0
    for k in range(16):
        d[k] = np.int32(flat[i + offsets[k]]) - p
        brighter |= np.int32(d[k] > t) << k
        darker |= np.int32(d[k] < -t) << k
    if not (_has_run9(brighter) or _has_run9(darker)):
        return -1
    s = _arc_score(d, m)
    return s if s >= t else -1


@nb.njit(cache=True, nogil=True)
def corner_scores(img: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """FAST scores (OpenCV's ``response``) of known corners (xs, ys) of ``img``."""
    w = img.shape[1]
    flat = img.ravel()
    offsets = CIRCLE[:, 1] * w + CIRCLE[:, 0]
    d = np.empty(16, np.int32)
    m = np.empty(32, np.int32)
    out = np.empty(xs.size, np.int32)
    for j in range(xs.size):
        out[j] = _pixel_score(flat, ys[j] * w + xs[j], offsets, 1, d, m)
    return out


def disc_half_widths(radius: int) -> np.ndarray:
    """Half-width of the orientation disc per row offset |v| = 0..radius, made symmetric
    about the diagonal (as ORB's patch is), so that rotating it maps it onto itself."""
    vmax = int(np.floor(radius * np.sqrt(2) / 2 + 1))
    vmin = int(np.ceil(radius * np.sqrt(2) / 2))
    umax = np.zeros(radius + 1, np.int64)
    for v in range(vmax + 1):
        umax[v] = int(np.round(np.sqrt(radius * radius - v * v)))
    v0 = 0
    for v in range(radius, vmin - 1, -1):
        while umax[v0] == umax[v0 + 1]:
            v0 += 1
        umax[v] = v0
        v0 += 1
    return umax


@nb.njit(cache=True, nogil=True)
def centroid_angles(
    padded: np.ndarray, pad: int, xs: np.ndarray, ys: np.ndarray, umax: np.ndarray
) -> np.ndarray:
    """Intensity-centroid orientation (degrees in [0, 360)) of points (xs, ys) of an image
    given padded by ``pad`` px, over the disc of half-widths ``umax``."""
    radius = umax.size - 1
    out = np.empty(xs.size, np.float32)
    for i in range(xs.size):
        cx = xs[i] + pad
        cy = ys[i] + pad
        m10 = 0
        m01 = 0
        for v in range(-radius, radius + 1):
            um = umax[abs(v)]
            row = 0
            for u in range(-um, um + 1):
                value = np.int64(padded[cy + v, cx + u])
                m10 += u * value
                row += value
            m01 += v * row
        angle = np.degrees(np.arctan2(np.float64(m01), np.float64(m10)))
        out[i] = angle + 360.0 if angle < 0 else angle
    return out


@nb.njit(cache=True, nogil=True)
def sad_refine(
    left: np.ndarray,
    right: np.ndarray,
    xl: np.ndarray,
    yl: np.ndarray,
    xr: np.ndarray,
    half: int,
    search: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sub-pixel stereo refinement on one pyramid level (ORB-SLAM's SAD step).

    For left point (xl, yl) and its coarse right column xr (level pixels), slide a
    (2·half+1)² patch, both sides normalised by their centre pixel, over xr ± search on
    the same row; fit a parabola through the best SAD and its neighbours.
    Returns the refined right column (float64), the best SAD, and a validity flag (the
    window stayed inside both images and the parabola vertex lies within ±1 px).
    """
    h, w = left.shape
    n = xl.size
    out = np.zeros(n, np.float64)
    best_sad = np.zeros(n, np.int64)
    valid = np.zeros(n, np.bool_)
    costs = np.empty(2 * search + 1, np.int64)
    for i in range(n):
        x, y, r = xl[i], yl[i], xr[i]
        if y - half < 0 or y + half >= h or x - half < 0 or x + half >= w:
            continue
        if r - search - half < 0 or r + search + half >= w:
            continue
        cl = np.int64(left[y, x])
        for k in range(2 * search + 1):
            c = r - search + k
            cr = np.int64(right[y, c])
            s = 0
            for dy in range(-half, half + 1):
                for dx in range(-half, half + 1):
                    a = np.int64(left[y + dy, x + dx]) - cl
                    b = np.int64(right[y + dy, c + dx]) - cr
                    s += abs(a - b)
            costs[k] = s
        k = 0
        for j in range(1, 2 * search + 1):
            if costs[j] < costs[k]:
                k = j
        if k == 0 or k == 2 * search:
            continue
        d1, d2, d3 = float(costs[k - 1]), float(costs[k]), float(costs[k + 1])
        denom = 2.0 * (d1 + d3 - 2.0 * d2)
        delta = (d1 - d3) / denom if denom != 0.0 else 0.0
        if delta < -1.0 or delta > 1.0:
            continue
        out[i] = r - search + k + delta
        best_sad[i] = costs[k]
        valid[i] = True
    return out, best_sad, valid
