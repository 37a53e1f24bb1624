"""ORB-SLAM's quadtree ("octree") keypoint distribution, as one linear pass.

ORB-SLAM splits the region into round(W/H) root nodes, then quarters every node holding
more than one keypoint, round after round, until there are at least as many nodes as
wanted; in the last round it splits the most populated nodes first and stops as soon as
the count is reached. The strongest keypoint of each final node survives.

Splitting a node that holds one keypoint leaves one non-empty child, so after d full rounds
the non-empty nodes are exactly the occupied cells of a uniform 2^d grid over each root.
With keypoints sorted once by their Morton (Z-order) code, the cell of depth d is a prefix
of the code and cells are contiguous runs, so the whole distribution is a sort and a few
linear scans (numba).
"""

import math

import numba as nb
import numpy as np

DEPTH = 15  # deepest level represented in the code: 2^15 cells a side


@nb.njit(cache=True, inline="always")
def _spread(v: int) -> int:
    v = (v | (v << 8)) & 0x00FF00FF
    v = (v | (v << 4)) & 0x0F0F0F0F
    v = (v | (v << 2)) & 0x33333333
    return (v | (v << 1)) & 0x55555555


@nb.njit(cache=True, nogil=True)
def _codes(x: np.ndarray, y: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """Morton codes of the points: root index above 2·DEPTH bits of interleaved x, y."""
    n = x.size
    n_roots = max(1, round((x1 - x0) / (y1 - y0)))
    root_w = (x1 - x0) / n_roots
    side = 1 << DEPTH
    codes = np.empty(n, np.int64)
    for i in range(n):
        fx = (x[i] - x0) / root_w
        root = min(max(int(fx), 0), n_roots - 1)
        qx = min(max(int((fx - root) * side), 0), side - 1)
        qy = min(max(int((y[i] - y0) / (y1 - y0) * side), 0), side - 1)
        codes[i] = (root << (2 * DEPTH)) | _spread(qx) | (_spread(qy) << 1)
    return codes


def _stable_argsort(keys: np.ndarray) -> np.ndarray:
    """``np.argsort(keys, kind="stable")`` for non-negative int64 keys, faster: the index is
    packed below the key so that NumPy's unstable sort of plain integers gives it."""
    bits = max(int(keys.size - 1).bit_length(), 1)
    if keys.size == 0 or int(keys.max()) >= 1 << (62 - bits):
        return np.argsort(keys, kind="stable")
    return np.sort((keys << bits) | np.arange(keys.size)) & ((1 << bits) - 1)


@nb.njit(cache=True, nogil=True)
def _nodes(c: np.ndarray, wanted: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """From sorted codes: each point's node after the full rounds (``parent``), whether it
    starts a child of its node, and each node's point and child counts."""
    n = c.size
    # cells at depth d = 1 + number of neighbours that separate at depth ≤ d
    per_depth = np.zeros(DEPTH + 2, np.int64)
    for i in range(n - 1):
        xor = c[i] ^ c[i + 1]
        if xor == 0:
            continue
        msb = math.frexp(float(xor))[1] - 1  # exact: codes stay below 2^53
        per_depth[max(min(DEPTH - msb // 2, DEPTH), 0)] += 1
    depth, cells = 0, 1 + per_depth[0]
    while depth < DEPTH and cells + per_depth[depth + 1] < wanted:
        depth += 1
        cells += per_depth[depth]
    # nodes after the full rounds (depth), and their children (depth + 1)
    shift_p = 2 * (DEPTH - depth)
    shift_c = 2 * max(DEPTH - depth - 1, 0)
    parent = np.empty(n, np.int64)
    child_start = np.zeros(n, np.bool_)
    n_parents = 0
    for i in range(n):
        if i == 0 or (c[i] >> shift_p) != (c[i - 1] >> shift_p):
            n_parents += 1
            child_start[i] = True
        elif (c[i] >> shift_c) != (c[i - 1] >> shift_c):
            child_start[i] = True
        parent[i] = n_parents - 1
    counts = np.zeros(n_parents, np.int64)
    children = np.zeros(n_parents, np.int64)
    for i in range(n):
        counts[parent[i]] += 1
        children[parent[i]] += child_start[i]
    return parent, child_start, counts, children


@nb.njit(cache=True, nogil=True)
def _strongest(
    order: np.ndarray, parent: np.ndarray, child_start: np.ndarray,
    children: np.ndarray, by_count: np.ndarray, response: np.ndarray, wanted: int,
) -> np.ndarray:  # fmt: skip
    """The last round (split the most populated nodes first until ``wanted`` nodes exist),
    then the strongest point of each final node (runs of the sorted order)."""
    n = order.size
    split = np.zeros(children.size, np.bool_)
    total = children.size
    for p in by_count:
        if total >= wanted:
            break
        split[p] = True
        total += children[p] - 1
    best = np.empty(n, np.int64)
    m = 0
    for i in range(n):
        new_parent = i == 0 or parent[i] != parent[i - 1]
        if new_parent or (split[parent[i]] and child_start[i]):
            best[m] = order[i]
            m += 1
        elif response[order[i]] > response[best[m - 1]]:
            best[m - 1] = order[i]
    return best[:m]


def _distribute(
    x: np.ndarray, y: np.ndarray, response: np.ndarray,
    x0: float, y0: float, x1: float, y1: float, wanted: int,
) -> np.ndarray:  # fmt: skip
    codes = _codes(x, y, x0, y0, x1, y1)
    order = _stable_argsort(codes)
    parent, child_start, counts, children = _nodes(codes[order], wanted)
    by_count = _stable_argsort(counts.max() - counts)  # most populated first
    keep = _strongest(order, parent, child_start, children, by_count, response, wanted)
    if keep.size > wanted:
        keep = keep[np.argsort(-response[keep], kind="stable")[:wanted]]
    return np.sort(keep)


def distribute_points(
    xs: np.ndarray, ys: np.ndarray, response: np.ndarray, w: int, h: int, wanted: int
) -> np.ndarray:
    """:func:`distribute` for integer points of a ``w`` × ``h`` level (the extractor's path)."""
    if xs.size <= wanted:
        return np.arange(xs.size)
    return _distribute(
        xs.astype(np.float64),
        ys.astype(np.float64),
        response.astype(np.float64),
        0.0,
        0.0,
        float(w),
        float(h),
        wanted,
    )


def distribute(
    xy: np.ndarray, response: np.ndarray, region: tuple[float, float, float, float], wanted: int
) -> np.ndarray:
    """Sorted indices of at most ``wanted`` keypoints spread over ``region`` (x0, y0, x1, y1).

    ``xy``: ``(N, 2)`` positions; ``response``: ``(N,)`` corner scores.
    """
    response = np.asarray(response, np.float64)
    if len(xy) <= wanted or wanted <= 0:
        return np.sort(np.argsort(-response, kind="stable")[: max(wanted, 0)])
    xy = np.asarray(xy, np.float64)
    return _distribute(xy[:, 0].copy(), xy[:, 1].copy(), response, *region, wanted)
