"""ORB-SLAM's quadtree ("octree") keypoint distribution, vectorised.

ORB-SLAM splits the region into round(W/H) root nodes, then quarters every node holding
more than one keypoint, round after round, until there are at least as many nodes as
wanted; in the last round it splits the most populated nodes first and stops as soon as
the count is reached. The strongest keypoint of each final node survives.

Splitting a node that holds one keypoint leaves one non-empty child, so after d full rounds
the non-empty nodes are exactly the occupied cells of a uniform 2^d grid over each root.
With keypoints sorted once by their Morton (Z-order) code, the cell of depth d is a prefix
of the code, cells are contiguous runs, and every round is a shift and a comparison.
"""

import numpy as np

DEPTH = 15  # deepest level represented in the code: 2^15 cells a side


def _spread(v: np.ndarray) -> np.ndarray:
    """Insert a zero bit between the bits of 16-bit integers (for Morton interleaving)."""
    v = v.astype(np.uint64)
    v = (v | (v << 8)) & 0x00FF00FF
    v = (v | (v << 4)) & 0x0F0F0F0F
    v = (v | (v << 2)) & 0x33333333
    return (v | (v << 1)) & 0x55555555


def _codes(xy: np.ndarray, region: tuple[float, float, float, float]) -> np.ndarray:
    x0, y0, x1, y1 = region
    n_roots = max(1, round((x1 - x0) / (y1 - y0)))
    side = 2**DEPTH
    fx = (xy[:, 0] - x0) / ((x1 - x0) / n_roots)
    root = np.clip(fx.astype(np.int64), 0, n_roots - 1)
    qx = np.clip(((fx - root) * side).astype(np.int64), 0, side - 1)
    qy = np.clip(((xy[:, 1] - y0) / (y1 - y0) * side).astype(np.int64), 0, side - 1)
    morton = _spread(qx) | (_spread(qy) << np.uint64(1))
    return (root.astype(np.uint64) << np.uint64(2 * DEPTH)) | morton


def _run_starts(keys: np.ndarray) -> np.ndarray:
    starts = np.ones(keys.size, dtype=bool)
    starts[1:] = keys[1:] != keys[:-1]
    return starts


def distribute(
    xy: np.ndarray, response: np.ndarray, region: tuple[float, float, float, float], wanted: int
) -> np.ndarray:
    """Sorted indices of at most ``wanted`` keypoints spread over ``region`` (x0, y0, x1, y1).

    ``xy``: ``(N, 2)`` positions; ``response``: ``(N,)`` corner scores.
    """
    if len(xy) <= wanted or wanted <= 0:
        return np.sort(np.argsort(-response, kind="stable")[: max(wanted, 0)])
    all_codes = _codes(xy, region)
    order = np.argsort(all_codes, kind="stable")
    codes = all_codes[order]
    # depth at which consecutive codes fall into different cells: DEPTH − ⌊msb(xor) / 2⌋
    xor = (codes[1:] ^ codes[:-1]).astype(np.float64)
    msb = np.frexp(xor)[1] - 1  # −1 where equal (never separate)
    separate = np.where(xor > 0, np.clip(DEPTH - msb // 2, 0, DEPTH), DEPTH + 1)
    cells_at = 1 + np.cumsum(np.bincount(separate, minlength=DEPTH + 2))
    # deepest depth still short of `wanted` cells (its next depth reaches it), at most DEPTH
    depth = int(min(np.searchsorted(cells_at, wanted) - 1, DEPTH)) if cells_at[0] < wanted else 0
    depth = max(depth, 0)
    coarse = codes >> np.uint64(2 * (DEPTH - depth))
    finer = codes >> np.uint64(2 * max(DEPTH - depth - 1, 0))
    parent_start, child_start = _run_starts(coarse), _run_starts(finer)
    parent = np.cumsum(parent_start) - 1
    counts = np.bincount(parent)
    children = np.bincount(parent, weights=child_start).astype(np.int64)
    # last round: split the most populated nodes first until `wanted` nodes exist
    by_size = np.argsort(-counts, kind="stable")
    total = counts.size + np.cumsum(children[by_size] - 1)
    split = np.zeros(counts.size, dtype=bool)
    split[by_size[: int(np.searchsorted(total, wanted) + 1)]] = True
    node = np.cumsum(np.where(split[parent], child_start, parent_start)) - 1
    best = np.lexsort((-response[order], node))
    keep = order[best[_run_starts(node[best])]]
    if keep.size > wanted:
        keep = keep[np.argsort(-response[keep], kind="stable")[:wanted]]
    return np.sort(keep)
