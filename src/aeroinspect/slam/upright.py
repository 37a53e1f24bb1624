"""Absolute pose with a known vertical: RANSAC over pairs of stereo points.

Where an IMU says where gravity points in the camera and the map knows its up direction,
a camera pose has four unknowns left: the turn about the vertical and the position. Two
matches of map points to keypoints with a stereo depth fix them (the horizontal
direction between the two points, seen in the map and in the camera, gives the turn;
either point then gives the position), against five for EPnP with no vertical. At the
inlier ratios of a relocalisation off the mapped path (a fifth of the matches right, or
fewer) a sample of two is all right 4 % of the time against 0.03 % for five, so 300
hypotheses find the pose where EPnP's 300 rarely do. The hypotheses are scored in
batches by their reprojection errors over all the matches (NumPy), as PnP-RANSAC scores
them. The tracker uses it only where it has no pose to go on (relocalisation).

Where the matches are mostly wrong — a texture that repeats, so that the right map point
is a keypoint's second or third nearest as often as its first — no sampling finds the
pose. :func:`upright_vote` then votes for it instead, as camera pose voting does for
image-based localisation with a known vertical (Zeisl, Sattler and Pollefeys, ICCV
2015): for each turn about the vertical every match implies one camera centre, and the
right matches agree on theirs while the wrong ones scatter over the whole map.
"""

from dataclasses import dataclass

import numpy as np


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking the direction ``a`` onto ``b``."""
    a, b = a / np.linalg.norm(a), b / np.linalg.norm(b)
    v, c = np.cross(a, b), float(a @ b)
    if c < -1.0 + 1e-12:  # opposite: half a turn about any axis square to a
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    V = _skew(v)
    return np.eye(3) + V + V @ V / (1.0 + c)


def upright_hypotheses(
    P_w: np.ndarray, X_c: np.ndarray, pairs: np.ndarray, up_w: np.ndarray, down_c: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Camera-to-world rotations ``(H, 3, 3)`` and camera centres ``(H, 3)``, one per pair
    ``(H, 2)`` of indices into the world points ``P_w`` and the same points in the camera
    ``X_c``, for a camera whose gravity ``down_c`` is the world's ``−up_w``."""
    u = up_w / np.linalg.norm(up_w)
    R_g = align(down_c, -u)  # camera axes → gravity-aligned axes (world's up is up)
    e1 = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(u, e1)
    i, j = pairs[:, 0], pairs[:, 1]
    d_w = P_w[i] - P_w[j]
    d_q = (X_c[i] - X_c[j]) @ R_g.T
    theta = np.arctan2(d_w @ e2, d_w @ e1) - np.arctan2(d_q @ e2, d_q @ e1)
    c, s = np.cos(theta)[:, None, None], np.sin(theta)[:, None, None]
    R_u = c * np.eye(3) + s * _skew(u) + (1.0 - c) * np.outer(u, u)  # about the vertical
    R_wc = R_u @ R_g

    def centre_by(k: np.ndarray) -> np.ndarray:
        return P_w[k] - np.einsum("hab,hb->ha", R_wc, X_c[k])

    centre = 0.5 * (centre_by(i) + centre_by(j))
    return R_wc, centre


def upright_ransac(
    P_w: np.ndarray,
    X_c: np.ndarray,
    xy: np.ndarray,
    K: np.ndarray,
    up_w: np.ndarray,
    down_c: np.ndarray,
    iterations: int = 300,
    threshold: float = 3.0,
    min_separation: float = 0.05,
    seed: int = 0,
    confidence: float = 0.999,
    chunk: int = 32,
) -> tuple[np.ndarray, np.ndarray] | None:
    """The pose ``T_cw`` with the most matches within ``threshold`` px, and its inlier
    mask, from up to ``iterations`` pairs of matches drawn from those with a stereo depth
    (rows of ``X_c`` finite); None when no pair is left. A pair is kept only when its two
    points lie ≥ ``min_separation`` m apart across the vertical and their heights differ
    alike in the map and in the camera (within 3 cm + 10 %: stereo depth's error), a test
    most wrong pairs fail at no cost. Hypotheses are scored ``chunk`` at a time, and the
    search stops once ``confidence`` says a pair of inliers was drawn (RANSAC's adaptive
    end: a fifth of the matches right needs 170 pairs, half of them 25).
    ``P_w (N, 3)`` the map points, ``X_c (N, 3)`` the keypoints' stereo points (NaN: none),
    ``xy (N, 2)`` the keypoints."""
    with_depth = np.flatnonzero(np.isfinite(X_c[:, 2]))
    if len(with_depth) < 2:
        return None
    rng = np.random.default_rng(seed)
    pairs = rng.choice(with_depth, (3 * iterations, 2))
    u = up_w / np.linalg.norm(up_w)
    R_g = align(down_c, -u)
    d_w = P_w[pairs[:, 0]] - P_w[pairs[:, 1]]
    d_q = (X_c[pairs[:, 0]] - X_c[pairs[:, 1]]) @ R_g.T
    rise_w, rise_q = d_w @ u, d_q @ u
    across = np.linalg.norm(d_w - np.outer(rise_w, u), axis=1)
    alike = np.abs(rise_w - rise_q) <= 0.03 + 0.1 * np.linalg.norm(d_w, axis=1)
    pairs = pairs[(pairs[:, 0] != pairs[:, 1]) & (across >= min_separation) & alike][:iterations]
    if len(pairs) == 0:
        return None
    best_count, best = -1, None
    needed = len(pairs)
    for lo in range(0, len(pairs), chunk):
        if lo >= needed:
            break
        R_wc, centre = upright_hypotheses(P_w, X_c, pairs[lo : lo + chunk], up_w, down_c)
        # every match in every hypothesis's camera: X = R_wcᵀ (P − c)
        X = np.einsum("hba,hnb->hna", R_wc, P_w[None, :, :] - centre[:, None, :])
        z = X[..., 2]
        front = z > 1e-6
        safe = np.where(front, z, 1.0)
        uv = np.stack(
            [K[0, 0] * X[..., 0] / safe + K[0, 2], K[1, 1] * X[..., 1] / safe + K[1, 2]],
            axis=-1,
        )
        ok = front & (np.linalg.norm(uv - xy[None], axis=-1) < threshold)
        counts = ok.sum(axis=1)
        k = int(np.argmax(counts))
        if counts[k] > best_count:
            best_count, best = int(counts[k]), (R_wc[k], centre[k], ok[k])
            w = best_count / len(P_w)
            if 0 < w < 1:
                needed = int(np.ceil(np.log(1 - confidence) / np.log(1 - w * w)))
            elif w >= 1:
                needed = 0
    R_wc, centre, inliers = best
    return _world_to_camera(R_wc, centre), inliers


def _world_to_camera(R_wc: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """``T_cw`` of a camera with rotation ``R_wc`` and centre ``centre`` (world)."""
    T_cw = np.eye(4)
    T_cw[:3, :3] = R_wc.T
    T_cw[:3, 3] = -R_wc.T @ centre
    return T_cw


@dataclass(frozen=True)
class VotedPose:
    """A peak of :func:`upright_vote`: how many distinct keypoints voted for it, the
    camera-to-world rotation and camera centre, and which matches voted (indices)."""

    votes: int
    R_wc: np.ndarray
    centre: np.ndarray
    members: np.ndarray

    @property
    def T_cw(self) -> np.ndarray:
        return _world_to_camera(self.R_wc, self.centre)


def _turn(u: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Rotations ``(H, 3, 3)`` by the angles ``psi`` (rad) about the unit axis ``u``."""
    c, s = np.cos(psi)[:, None, None], np.sin(psi)[:, None, None]
    return c * np.eye(3) + s * _skew(u) + (1.0 - c) * np.outer(u, u)


def _fullest(key: np.ndarray, want: int, least: int) -> list[np.ndarray]:
    """The entries (indices into ``key``) of up to ``want`` of the most frequent values
    of ``key`` with ≥ ``least`` entries each. Values are counted in a hash table (a
    multiplicative hash, ``np.bincount``: no sort of the whole array); the fullest
    buckets' entries are then told apart by their exact values."""
    bits = max(12, int(np.ceil(np.log2(max(len(key), 2)))) + 1)
    h = ((key.astype(np.uint64) * np.uint64(0x9E3779B97F4A7C15)) >> np.uint64(64 - bits)).astype(
        np.int64
    )
    counts = np.bincount(h, minlength=1 << bits)
    top = np.argpartition(-counts, want)[:want] if len(counts) > want else np.arange(len(counts))
    top = top[counts[top] >= least]
    mark = np.zeros(len(counts), bool)
    mark[top] = True
    chosen = np.flatnonzero(mark[h])
    _, inverse, n = np.unique(key[chosen], return_inverse=True, return_counts=True)
    order = np.argsort(inverse, kind="stable")
    groups = np.split(chosen[order], np.cumsum(n)[:-1])
    full = [g for g in groups if len(g) >= least]
    full.sort(key=len, reverse=True)
    return full[:want]


def upright_vote(
    P_w: np.ndarray,
    X_c: np.ndarray,
    keypoint: np.ndarray,
    up_w: np.ndarray,
    down_c: np.ndarray,
    yaw_step: float = 2.0,
    cell: float = 0.08,
    peaks: int = 8,
    min_votes: int = 6,
    apart: float = 0.25,
    apart_deg: float = 10.0,
) -> list[VotedPose]:
    """Poses voted for by 3-D matches with a known vertical, strongest first. For each
    turn ψ about the vertical (every ``yaw_step`` degrees) each match — a map point
    ``P_w`` and the same point ``X_c`` in the camera, from stereo — implies the camera
    centre ``P_w − R(ψ) X_c``; the centres are counted in cubes of ``cell`` m (on two
    grids half a cell apart, so that a cluster on a cube's face is not split). A peak's
    votes are the distinct keypoints (``keypoint``: each match's, as a keypoint may
    match several map points) in its cube. Up to ``peaks`` peaks with ≥ ``min_votes``
    are returned, each more than ``apart`` m or ``apart_deg`` from every stronger one
    (nearer ones are the same pose to a refinement, and would crowd out the look-alikes
    that a ratio test must see). Rows of ``X_c`` must be finite. ``P_w, X_c (N, 3)``."""
    if len(P_w) < min_votes:
        return []
    u = up_w / np.linalg.norm(up_w)
    R_g = align(down_c, -u)
    Q = X_c @ R_g.T  # the camera's points in gravity-aligned axes
    psi = np.radians(np.arange(0.0, 360.0, yaw_step))
    R_u = _turn(u, psi)
    centres = P_w[None] - Q @ R_u.transpose(0, 2, 1)  # (H, N, 3)
    reach = float(np.linalg.norm(Q, axis=1).max())  # bounds of every centre, at no cost
    low, high = P_w.min(axis=0) - reach, P_w.max(axis=0) + reach
    found: list[tuple[int, int, np.ndarray]] = []  # (votes, turn, members)
    for offset in (0.0, 0.5):
        lo = np.floor(low / cell + offset).astype(np.int64)
        span = np.floor(high / cell + offset).astype(np.int64) - lo + 1
        cube = np.floor(centres / cell + offset).astype(np.int64)
        cube -= lo
        key = cube[..., 0] * (span[1] * span[2])
        key += cube[..., 1] * span[2]
        key += cube[..., 2]
        key += np.arange(len(psi))[:, None] * span.prod()
        key = key.ravel()
        for flat in _fullest(key, 8 * peaks, min_votes):
            members = flat % len(P_w)
            found.append((len(np.unique(keypoint[members])), int(flat[0] // len(P_w)), members))
    found.sort(key=lambda f: -f[0])
    out: list[VotedPose] = []
    kept: list[int] = []  # the turn of each peak in out
    near = int(round(apart_deg / yaw_step))
    for votes, h, members in found:
        if votes < min_votes or len(out) == peaks:
            break
        centre = centres[h, members].mean(axis=0)
        if any(
            np.linalg.norm(centre - o.centre) <= apart
            and min(abs(h - k), len(psi) - abs(h - k)) <= near
            for o, k in zip(out, kept, strict=True)
        ):
            continue
        kept.append(h)
        out.append(VotedPose(votes, R_u[h] @ R_g, centre, members))
    return out
