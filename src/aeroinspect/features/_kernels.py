"""Numba kernels for the extractor's loops: FAST scores of detected corners, the grid-cell
bookkeeping of the two FAST passes, the intensity-centroid orientation (a loop over a disc
per keypoint) and the stereo SAD refinement; and for the matchers: the neighbours of
projected points (a grid query) and paired Hamming distances."""

import numba as nb
import numpy as np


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


# FAST's 16-pixel Bresenham circle of radius 3, in order (OpenCV's offsets for pattern 16)
CIRCLE_DX = (0, 1, 2, 3, 3, 3, 2, 1, 0, -1, -2, -3, -3, -3, -2, -1)
CIRCLE_DY = (3, 3, 2, 1, 0, -1, -2, -3, -3, -3, -2, -1, 0, 1, 2, 3)


@nb.njit(cache=True, nogil=True)
def fast_scores(image: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """FAST-9 scores ``(N,) int32`` of corners at (xs, ys) (≥ 3 px inside the image): the
    largest t such that 9 contiguous circle pixels are all brighter than the centre by more
    than t, or all darker, minus 1 — OpenCV's ``KeyPoint.response`` for a corner it
    detected, whatever its threshold, without building a Python object per corner."""
    out = np.empty(xs.size, np.int32)
    d = np.empty(25, np.int32)
    for i in range(xs.size):
        x = xs[i]
        y = ys[i]
        centre = np.int32(image[y, x])
        for k in range(16):
            d[k] = centre - np.int32(image[y + CIRCLE_DY[k], x + CIRCLE_DX[k]])
        for k in range(9):
            d[16 + k] = d[k]
        darker = 0  # best arc of pixels darker than the centre: max over arcs of min d
        brighter = 0  # best arc of brighter pixels, negated: min over arcs of max d
        for k in range(0, 16, 2):  # arcs k..k+8 and k+1..k+9 share d[k+1..k+8]
            lo = d[k + 1]
            hi = d[k + 1]
            for j in range(k + 2, k + 9):
                lo = min(lo, d[j])
                hi = max(hi, d[j])
            darker = max(darker, min(lo, d[k]), min(lo, d[k + 9]))
            brighter = min(brighter, max(hi, d[k]), max(hi, d[k + 9]))
        out[i] = max(darker, -brighter) - 1
    return out


@nb.njit(cache=True, inline="always")
def _cell(xy: np.ndarray, i: int, nx: int, ny: int, w: int, h: int) -> tuple[int, int]:
    """Grid cell (row, column) of point i of a w × h image: (⌊y·ny/h⌋, ⌊x·nx/w⌋)."""
    return xy[i, 1] * ny // h, xy[i, 0] * nx // w


@nb.njit(cache=True, nogil=True)
def empty_cells(xy: np.ndarray, nx: int, ny: int, w: int, h: int) -> np.ndarray:
    """``(ny, nx)`` flags of the grid cells of a w × h image that hold none of the points
    ``xy (N, 2)``."""
    empty = np.ones((ny, nx), np.bool_)
    for i in range(xy.shape[0]):
        empty[_cell(xy, i, nx, ny, w, h)] = False
    return empty


@nb.njit(cache=True, nogil=True)
def in_flagged_cells(
    xy: np.ndarray, score: np.ndarray, flagged: np.ndarray, w: int, h: int, below: int
) -> np.ndarray:
    """Mask of the points ``xy (N, 2)`` that lie in a flagged cell (grid as in
    :func:`empty_cells`) and score below ``below``."""
    ny, nx = flagged.shape
    keep = np.empty(xy.shape[0], np.bool_)
    for i in range(xy.shape[0]):
        keep[i] = score[i] < below and flagged[_cell(xy, i, nx, ny, w, h)]
    return keep


@nb.njit(cache=True, nogil=True)
def blank_outside(image: np.ndarray, flagged: np.ndarray, reach: int) -> np.ndarray:
    """``image`` with every pixel farther than ``reach`` px (Chebyshev) from the cells
    flagged in ``flagged`` (grid as in :func:`empty_cells`: cell c spans columns
    ⌈c·w/nx⌉ to ⌈(c+1)·w/nx⌉ − 1) set to 0: row by row, the column runs of the cells
    flagged within ``reach`` rows, widened by ``reach``, are copied."""
    h, w = image.shape
    ny, nx = flagged.shape
    out = np.zeros_like(image)
    near = np.empty(nx, np.bool_)
    for y in range(h):
        r_lo = max(y - reach, 0) * ny // h
        r_hi = min(y + reach, h - 1) * ny // h
        for c in range(nx):
            near[c] = False
            for r in range(r_lo, r_hi + 1):
                near[c] = near[c] or flagged[r, c]
        c = 0
        while c < nx:
            if not near[c]:
                c += 1
                continue
            first = c
            while c < nx and near[c]:
                c += 1
            lo = max(-(-first * w // nx) - reach, 0)
            hi = min(-(-c * w // nx) + reach, w)
            for x in range(lo, hi):
                out[y, x] = image[y, x]
    return out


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
        m10 = 0  # int32 sums (|u|·255·31² < 2^31): the row loops vectorise
        m01 = 0
        centre = padded[cy]
        for u in range(-radius, radius + 1):
            m10 += u * np.int32(centre[cx + u])
        for v in range(1, radius + 1):  # rows v above and below the centre together
            um = umax[v]
            top = padded[cy - v]
            bottom = padded[cy + v]
            column = np.int32(0)
            for u in range(-um, um + 1):
                t = np.int32(top[cx + u])
                b = np.int32(bottom[cx + u])
                column += b - t
                m10 += u * (t + b)
            m01 += v * column
        angle = np.degrees(np.arctan2(np.float64(m01), np.float64(m10)))
        out[i] = angle + 360.0 if angle < 0 else angle
    return out


@nb.njit(cache=True, inline="always", fastmath=True)
def _sad_point(
    left: np.ndarray, right: np.ndarray, x: int, y: int, r: int, half: int, search: int,
    window: np.ndarray, strip: np.ndarray, columns: np.ndarray, offset: np.ndarray,
    costs: np.ndarray,
) -> tuple[float, float, bool]:  # fmt: skip
    """:func:`sad_refine` of one point, in the given work arrays (sized for ``search``
    or more): the refined right column, the least SAD per pixel and the validity flag."""
    h, w = left.shape
    side = 2 * half + 1
    area = side * side
    span = 2 * search + 1
    if y - half < 0 or y + half >= h or x - half < 0 or x + half >= w:
        return 0.0, 0.0, False
    if r - search - half < 0 or r + search + half >= w:
        return 0.0, 0.0, False
    mean_left = np.float32(0.0)
    for a in range(side):
        for b in range(side):
            v = left[y - half + a, x - half + b]
            window[a, b] = v
            mean_left += v
        for b in range(side + span - 1):
            strip[a, b] = right[y - half + a, r - search - half + b]
    mean_left /= area
    for b in range(side + span - 1):
        total = np.float32(0.0)
        for a in range(side):
            total += strip[a, b]
        columns[b] = total
    for k in range(span):
        total = np.float32(0.0)
        for b in range(side):
            total += columns[k + b]
        offset[k] = total / area - mean_left
        costs[k] = 0.0
    for a in range(side):
        for b in range(side):
            v = window[a, b]
            for k in range(span):
                costs[k] += abs(v - strip[a, b + k] + offset[k])
    k = 0
    for j in range(1, span):
        if costs[j] < costs[k]:
            k = j
    if k == 0 or k == 2 * search:
        return 0.0, 0.0, False
    d1, d2, d3 = np.float64(costs[k - 1]), np.float64(costs[k]), np.float64(costs[k + 1])
    denom = 2.0 * (d1 + d3 - 2.0 * d2)
    delta = (d1 - d3) / denom if denom != 0.0 else 0.0
    if delta < -1.0 or delta > 1.0:
        return 0.0, 0.0, False
    return r - search + k + delta, d2 / area, True


@nb.njit(cache=True)
def _sad_buffers(half: int, search: int) -> tuple:
    side = 2 * half + 1
    span = 2 * search + 1
    return (
        np.empty((side, side), np.float32),
        np.empty((side, side + span - 1), np.float32),
        np.empty(side + span - 1, np.float32),
        np.empty(span, np.float32),
        np.empty(span, np.float32),
    )


@nb.njit(cache=True, nogil=True, fastmath=True)
def sad_refine(
    left: np.ndarray,
    right: np.ndarray,
    xl: np.ndarray,
    yl: np.ndarray,
    xr: np.ndarray,
    half: int,
    search: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sub-pixel stereo refinement on one pyramid level (ORB-SLAM's SAD step, zero-mean).

    For left point (xl, yl) and its coarse right column xr (level pixels), slide a
    (2·half+1)² patch, each side less its own mean, over xr ± search on the same row; fit
    a parabola through the least SAD and its neighbours. ORB-SLAM subtracts the centre
    pixel instead; a mean over the window carries (2·half+1)× less sensor noise than one
    pixel, and on dark, noisy frames that halves the share of disparities off by more
    than a pixel (see :func:`aeroinspect.features.matching.stereo_match`). ``left`` and
    ``right`` are float32 images. Returns the refined right column (float64), the least
    SAD per pixel of the window, and a validity flag (the window stayed inside both
    images and the parabola vertex lies within ±1 px).

    Each point's window and right strip are copied to small contiguous arrays; the right
    means come from the strip's column sums, and the SADs of all 2·search+1 positions
    accumulate together (float32, vectorised): about 3× faster than a window at a time in
    float64, within ~1e-6 px of it.
    """
    n = xl.size
    out = np.zeros(n, np.float64)
    best_sad = np.zeros(n, np.float64)
    valid = np.zeros(n, np.bool_)
    window, strip, columns, offset, costs = _sad_buffers(half, search)
    for i in range(n):
        out[i], best_sad[i], valid[i] = _sad_point(
            left, right, xl[i], yl[i], xr[i], half, search, window, strip, columns, offset,
            costs,
        )  # fmt: skip
    return out, best_sad, valid


@nb.njit(cache=True, nogil=True, fastmath=True)
def stereo_refine(
    levels_l, levels_r, scales: np.ndarray, lx: np.ndarray, ly: np.ndarray,
    octave: np.ndarray, rx: np.ndarray, half: int, search: int,
    min_d: float, max_d: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """The SAD step of stereo matching for pairs (left keypoint at (lx, ly) of ``octave``,
    level-0 px; its right keypoint at column rx), on smoothed pyramids ``levels_l``,
    ``levels_r`` (tuples of float32 levels; ``scales`` per level): :func:`sad_refine`
    at the keypoint's octave over ±``search``, then, above octave 0, again at level 0 over
    ±⌈scale⌉ px around that result. Returns the disparity (level-0 px, ≥ 0.01), the SAD
    and a flag (both passes valid, disparity in [min_d, max_d])."""
    n = lx.size
    disparity = np.zeros(n, np.float64)
    cost = np.zeros(n, np.float64)
    ok = np.zeros(n, np.bool_)
    reach = max(search, int(np.ceil(scales.max())))
    window, strip, columns, offset, costs = _sad_buffers(half, reach)
    for i in range(n):
        o = octave[i]
        s = scales[o]
        s32 = np.float32(s)
        xl = int(np.rint(lx[i] / s32))
        yl = int(np.rint(ly[i] / s32))
        xr = int(np.rint(rx[i] / s32))
        ur, sad, valid = _sad_point(
            levels_l[o], levels_r[o], xl, yl, xr, half, search, window, strip, columns,
            offset, costs,
        )  # fmt: skip
        right_x = s * ur
        left_x = s * xl
        if valid and o > 0:  # the octave fixes the match; level 0 the sub-pixel disparity
            x0 = int(np.rint(lx[i]))
            left_x = np.float64(x0)
            right_x, sad, valid = _sad_point(
                levels_l[0], levels_r[0], x0, int(np.rint(ly[i])), int(np.rint(right_x)),
                half, int(np.ceil(s)), window, strip, columns, offset, costs,
            )  # fmt: skip
        d = left_x - right_x
        if valid and d >= min_d and d <= max_d:
            disparity[i] = max(d, 0.01)
            cost[i] = sad
            ok[i] = True
    return disparity, cost, ok


@nb.njit(cache=True, inline="always")
def _append_sorted(i: int, found: np.ndarray, count: int, rows: list, cols: list) -> None:
    """Append (i, k) for the first ``count`` entries of ``found``, k ascending."""
    sel = np.sort(found[:count])
    for s in range(count):
        rows.append(i)
        cols.append(sel[s])


@nb.njit(cache=True, nogil=True, inline="always")
def _ball(i, centres, x0, y0, cell, nx, ny, start, sx, sy, sr2, order, ki, at, write) -> int:
    """How many grid points lie within their radius of centre i; with ``write`` their
    indices go to ``ki[at:]``, ascending (insertion: a ball holds a few)."""
    px, py = centres[i, 0], centres[i, 1]
    cx = int(np.floor((px - x0) / cell))
    cy = int(np.floor((py - y0) / cell))
    count = 0
    for gy in range(max(cy - 1, 0), min(cy + 2, ny)):
        for gx in range(max(cx - 1, 0), min(cx + 2, nx)):
            c = gy * nx + gx
            for s in range(start[c], start[c + 1]):
                dx, dy = sx[s] - px, sy[s] - py
                if dx * dx + dy * dy <= sr2[s]:
                    if write:
                        k = order[s]
                        j = at + count
                        while j > at and ki[j - 1] > k:
                            ki[j] = ki[j - 1]
                            j -= 1
                        ki[j] = k
                    count += 1
    return count


@nb.njit(cache=True, nogil=True)
def pairs_within(
    centres: np.ndarray, xy: np.ndarray, radius: np.ndarray, cell: float
) -> tuple[np.ndarray, np.ndarray]:
    """Every (centre i, point k) with ‖xy[k] − centres[i]‖ ≤ radius[k] (each point has a
    radius of its own), sorted by i and then k: what a KD-tree's ball query at the
    largest radius gives after the per-point radius check, from a grid of ``cell`` px
    (≥ the largest radius): the points counting-sorted into it (with their coordinates
    and squared radii, for locality), the pairs counted, then written."""
    n, m = centres.shape[0], xy.shape[0]
    if n == 0 or m == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    x0, y0 = xy[:, 0].min(), xy[:, 1].min()
    nx = int((xy[:, 0].max() - x0) // cell) + 1
    ny = int((xy[:, 1].max() - y0) // cell) + 1
    key = np.empty(m, np.int64)
    start = np.zeros(nx * ny + 1, np.int64)
    for k in range(m):
        key[k] = int((xy[k, 1] - y0) // cell) * nx + int((xy[k, 0] - x0) // cell)
        start[key[k] + 1] += 1
    for c in range(nx * ny):
        start[c + 1] += start[c]
    fill = start[:-1].copy()
    order = np.empty(m, np.int64)  # k ascending within a cell
    sx, sy, sr2 = np.empty(m), np.empty(m), np.empty(m)
    for k in range(m):
        s = fill[key[k]]
        fill[key[k]] += 1
        order[s], sx[s], sy[s], sr2[s] = k, xy[k, 0], xy[k, 1], radius[k] * radius[k]
    counts = np.empty(n, np.int64)
    unused = np.empty(0, np.int64)
    for i in range(n):
        counts[i] = _ball(
            i, centres, x0, y0, cell, nx, ny, start, sx, sy, sr2, order, unused, 0, False
        )
    pi = np.empty(counts.sum(), np.int64)
    ki = np.empty_like(pi)
    at = 0
    for i in range(n):
        _ball(i, centres, x0, y0, cell, nx, ny, start, sx, sy, sr2, order, ki, at, True)
        for q in range(at, at + counts[i]):
            pi[q] = i
        at += counts[i]
    return pi, ki


@nb.njit(cache=True, nogil=True)
def unique_best_matches(
    pi: np.ndarray,
    ki: np.ndarray,
    dist: np.ndarray,
    octave: np.ndarray,
    n_keypoints: int,
    max_dist: float,
    ratio: float,
) -> tuple[np.ndarray, np.ndarray]:
    """ORB-SLAM's choice among candidate pairs (point i, keypoint k) at distance ``dist``,
    given sorted by i and then k (as :func:`pairs_within` gives them): each point takes
    its keypoint of least distance (the lowest k among equals) when that distance is
    ≤ ``max_dist`` and < ``ratio`` × the next candidate's in (distance, k) order — a
    next candidate at another octave than the best does not count (ORB-SLAM's ratio test
    within the octave); then each keypoint keeps the point of least distance (the lowest
    i among equals). Returns the (i, k) pairs kept, k ascending."""
    m = pi.size
    owner = np.full(n_keypoints, -1, np.int64)
    owner_d = np.empty(n_keypoints)
    s = 0
    while s < m:
        i = pi[s]
        d1 = d2 = np.inf
        k1 = k2 = -1
        while s < m and pi[s] == i:
            d, k = dist[s], ki[s]
            if d < d1:
                d2, k2, d1, k1 = d1, k1, d, k
            elif d < d2:
                d2, k2 = d, k
            s += 1
        second = d2 if k2 >= 0 and octave[k2] == octave[k1] else np.inf
        keep = d1 <= max_dist and d1 < ratio * second
        if keep and (owner[k1] < 0 or d1 < owner_d[k1]):
            owner[k1], owner_d[k1] = i, d1
    ks = np.flatnonzero(owner >= 0)
    return owner[ks], ks


@nb.njit(cache=True, inline="always")
def _popcount_distance(a: np.ndarray, i: int, b: np.ndarray, j: int) -> int:
    """Hamming distance of row i of ``a`` and row j of ``b`` (``(N, W) uint64`` words)."""
    total = 0
    for w in range(a.shape[1]):
        v = a[i, w] ^ b[j, w]
        v = v - ((v >> np.uint64(1)) & np.uint64(0x5555555555555555))
        v = (v & np.uint64(0x3333333333333333)) + (
            (v >> np.uint64(2)) & np.uint64(0x3333333333333333)
        )
        v = (v + (v >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
        total += int((v * np.uint64(0x0101010101010101)) >> np.uint64(56))
    return total


@nb.njit(cache=True, nogil=True)
def paired_hamming(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamming distance of row i of ``a`` with row i of ``b`` (``(N, W) uint64`` words)."""
    out = np.empty(a.shape[0], np.int64)
    for i in range(a.shape[0]):
        out[i] = _popcount_distance(a, i, b, i)
    return out


@nb.njit(cache=True, inline="always")
def _row_candidate(i, j, lx, ly, lo, rx, ry, rscale, ro, min_d, max_d) -> bool:
    """Whether right keypoint j is a stereo candidate of left keypoint i: within
    2·rscale[j] rows, octaves at most one apart, disparity in [min_d, max_d]."""
    if abs(ly[i] - ry[j]) > np.float32(2.0) * rscale[j] or abs(lo[i] - ro[j]) > 1:
        return False
    d = lx[i] - rx[j]
    return d >= min_d and d <= max_d


@nb.njit(cache=True, nogil=True)
def stereo_row_pairs(
    lx: np.ndarray,
    ly: np.ndarray,
    lo: np.ndarray,
    rx: np.ndarray,
    ry: np.ndarray,
    rscale: np.ndarray,
    ro: np.ndarray,
    min_d: np.float32,
    max_d: np.float32,
) -> tuple[np.ndarray, np.ndarray]:
    """The candidate pairs of stereo matching (ORB-SLAM's row buckets): every (left i,
    right j) with |ly[i] − ry[j]| ≤ 2·rscale[j], octaves at most one apart and disparity
    lx[i] − rx[j] in [min_d, max_d]; sorted by i, then j. The right keypoints are sorted
    by row once; each left keypoint scans the rows within 2·max(rscale) of its own."""
    n, m = lx.size, rx.size
    if n == 0 or m == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    order = np.argsort(ry, kind="mergesort")
    rows = ry[order]
    reach = np.float32(2.0) * rscale.max()
    li, ri = [], []
    found = np.empty(m, np.int64)
    for i in range(n):
        start = np.searchsorted(rows, ly[i] - reach, side="left")
        stop = np.searchsorted(rows, ly[i] + reach, side="right")
        count = 0
        for t in range(start, stop):
            j = order[t]
            if _row_candidate(i, j, lx, ly, lo, rx, ry, rscale, ro, min_d, max_d):
                found[count] = j
                count += 1
        _append_sorted(i, found, count, li, ri)
    return np.array(li, np.int64), np.array(ri, np.int64)


@nb.njit(cache=True, nogil=True)
def stereo_row_nearest(
    lx: np.ndarray,
    ly: np.ndarray,
    lo: np.ndarray,
    ld: np.ndarray,
    rx: np.ndarray,
    ry: np.ndarray,
    rscale: np.ndarray,
    ro: np.ndarray,
    rd: np.ndarray,
    min_d: np.float32,
    max_d: np.float32,
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`stereo_row_pairs` and :func:`nearest_per_row` of their Hamming distances in
    one pass, for binary descriptors ``ld``, ``rd`` (``(N, W) uint64`` words): each left
    keypoint's allowed right keypoint of least distance (the lowest index on a tie) and
    that distance (−1 and ∞ where none is allowed), without listing the pairs."""
    n, m = lx.size, rx.size
    best = np.full(n, -1, np.int64)
    best_d = np.full(n, np.inf)
    if n == 0 or m == 0:
        return best, best_d
    order = np.argsort(ry, kind="mergesort")
    rows = ry[order]
    reach = np.float32(2.0) * rscale.max()
    for i in range(n):
        start = np.searchsorted(rows, ly[i] - reach, side="left")
        stop = np.searchsorted(rows, ly[i] + reach, side="right")
        for t in range(start, stop):
            j = order[t]
            if _row_candidate(i, j, lx, ly, lo, rx, ry, rscale, ro, min_d, max_d):
                h = _popcount_distance(ld, i, rd, j)
                if h < best_d[i] or (h == best_d[i] and j < best[i]):
                    best_d[i] = h
                    best[i] = j
    return best, best_d


@nb.njit(cache=True, nogil=True)
def nearest_per_row(
    rows: np.ndarray, cols: np.ndarray, dist: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray]:
    """For pairs sorted by row (and column within a row), each row's column of least
    distance, the lowest column on a tie (−1 and ∞ for a row without pairs)."""
    best = np.full(n, -1, np.int64)
    best_d = np.full(n, np.inf)
    for k in range(rows.size):
        i = rows[k]
        if dist[k] < best_d[i]:
            best_d[i] = dist[k]
            best[i] = cols[k]
    return best, best_d


@nb.njit(cache=True, nogil=True)
def epipolar_candidates(
    lines: np.ndarray, x: np.ndarray, y: np.ndarray, reach: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Every (i, j) whose point (x[j], y[j]) lies within reach[j] px of the line
    lines[i] = (a, b, c) (a·x + b·y + c = 0); sorted by i, then j."""
    n, m = lines.shape[0], x.size
    li, ri = [], []
    for i in range(n):
        a, b, c = lines[i, 0], lines[i, 1], lines[i, 2]
        norm = np.sqrt(a * a + b * b)
        for j in range(m):
            if abs(a * x[j] + b * y[j] + c) / norm <= reach[j]:
                li.append(i)
                ri.append(j)
    return np.array(li, np.int64), np.array(ri, np.int64)


@nb.njit(cache=True, nogil=True)
def best_two_per_row(
    rows: np.ndarray, cols: np.ndarray, dist: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For pairs sorted by row (and column within a row): each row's column of least
    distance (the lowest column on a tie), that distance and the least distance of its
    other columns (−1, ∞, ∞ for a row without pairs; ∞ second for a row with one)."""
    best = np.full(n, -1, np.int64)
    first = np.full(n, np.inf)
    second = np.full(n, np.inf)
    for k in range(rows.size):
        i, d = rows[k], dist[k]
        if d < first[i]:
            second[i] = first[i]
            first[i] = d
            best[i] = cols[k]
        elif d < second[i]:
            second[i] = d
    return best, first, second
