"""Monocular initialisation from two frames (ORB-SLAM's Initializer).

Both a homography and a fundamental matrix are fitted with RANSAC to the matches and
scored by their symmetric transfer errors (χ² gates 5.991 per image for H, 3.841 for F);
H is chosen when S_H / (S_H + S_F) > 0.45 (a planar or low-parallax scene). The motion of
the chosen model is recovered: for F, from an essential matrix fitted anew by the
five-point solver under ``cv2.USAC_ACCURATE`` (locally optimised RANSAC with a final
least-squares fit; same gate) and ``cv2.recoverPose``. On 14 TUM fr2/desk pairs five
frames apart, the eight-point F turned into E, as ORB-SLAM does, gave a wrong motion
(fewer than 30 good points of ~300 matches) on 4; plain five-point RANSAC on none, but
with rotation errors up to 2.2°; USAC_ACCURATE at most 0.73°. For H, the motion is the
best of ``cv2.decomposeHomographyMat``'s solutions. The inliers are triangulated, and
points are kept when they lie in front of both cameras, reproject within 2 px and subtend
at least ``min_parallax_deg``. The scale is normalised so that the median depth in the
first camera is 1 (monocular scale is arbitrary).
"""

from dataclasses import dataclass

import cv2
import numpy as np

CHI2_1DOF = 3.841
CHI2_2DOF = 5.991


@dataclass(frozen=True)
class Initialisation:
    """Pose of camera 2 in camera 1's frame (``R``, unit-median-depth ``t``: x2 = R·x1 + t),
    the triangulated points (camera-1 frame), the match indices they come from, the model
    (``"H"`` or ``"F"``), its score ratio and the median parallax (degrees)."""

    R: np.ndarray
    t: np.ndarray
    points: np.ndarray
    matches: np.ndarray
    model: str
    ratio_h: float
    parallax_deg: float


def _score_h(
    H: np.ndarray, p1: np.ndarray, p2: np.ndarray, sigma: float
) -> tuple[float, np.ndarray]:
    def transfer(M: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        q = np.column_stack([a, np.ones(len(a))]) @ M.T
        return np.sum((q[:, :2] / q[:, 2:3] - b) ** 2, axis=1) / sigma**2

    e1, e2 = transfer(H, p1, p2), transfer(np.linalg.inv(H), p2, p1)
    ok = (e1 < CHI2_2DOF) & (e2 < CHI2_2DOF)
    return float(np.sum(np.where(ok, 2 * CHI2_2DOF - e1 - e2, 0.0))), ok


def _score_f(
    F: np.ndarray, p1: np.ndarray, p2: np.ndarray, sigma: float
) -> tuple[float, np.ndarray]:
    h1, h2 = np.column_stack([p1, np.ones(len(p1))]), np.column_stack([p2, np.ones(len(p2))])
    l2, l1 = h1 @ F.T, h2 @ F  # epipolar lines in image 2 and image 1
    num2, num1 = np.sum(l2 * h2, axis=1) ** 2, np.sum(l1 * h1, axis=1) ** 2
    e2 = num2 / (l2[:, 0] ** 2 + l2[:, 1] ** 2) / sigma**2
    e1 = num1 / (l1[:, 0] ** 2 + l1[:, 1] ** 2) / sigma**2
    ok = (e1 < CHI2_1DOF) & (e2 < CHI2_1DOF)
    return float(np.sum(np.where(ok, 2 * CHI2_2DOF - e1 - e2, 0.0))), ok


def _triangulate(
    K: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    p1: np.ndarray,
    p2: np.ndarray,
    min_parallax_deg: float,
) -> tuple[np.ndarray, np.ndarray, float]:
    P1 = K @ np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = K @ np.hstack([R, t.reshape(3, 1)])
    X = cv2.triangulatePoints(P1, P2, p1.T.astype(np.float64), p2.T.astype(np.float64))
    X = (X[:3] / X[3]).T
    X2 = X @ R.T + t.reshape(3)
    c2 = -R.T @ t.reshape(3)  # camera 2 centre in camera 1's frame
    cos = np.sum(X * (X - c2), axis=1) / (
        np.linalg.norm(X, axis=1) * np.linalg.norm(X - c2, axis=1)
    )
    parallax = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    with np.errstate(divide="ignore", invalid="ignore"):
        r1 = (X @ K.T)[:, :2] / X[:, 2:3]
        r2 = (X2 @ K.T)[:, :2] / X2[:, 2:3]
    err = np.maximum(np.sum((r1 - p1) ** 2, axis=1), np.sum((r2 - p2) ** 2, axis=1))
    good = (X[:, 2] > 0) & (X2[:, 2] > 0) & (err < 4.0) & (parallax >= min_parallax_deg)
    return X, good, float(np.median(parallax[good])) if good.any() else 0.0


def initialise(
    p1: np.ndarray,
    p2: np.ndarray,
    K: np.ndarray,
    sigma: float = 1.0,
    min_points: int = 50,
    min_parallax_deg: float = 1.0,
    seed: int = 0,
) -> Initialisation | None:
    """Two-view initialisation from matched undistorted pixels ``p1``, ``p2`` ``(N, 2)``;
    None when it is not well conditioned (too few good points or too little parallax)."""
    if len(p1) < max(min_points, 8):
        return None
    cv2.setRNGSeed(seed)
    H, _ = cv2.findHomography(p1, p2, cv2.RANSAC, 2.0 * sigma * np.sqrt(CHI2_2DOF))
    F, _ = cv2.findFundamentalMat(p1, p2, cv2.FM_RANSAC, sigma * np.sqrt(CHI2_1DOF), 0.999)
    if H is None or F is None or F.shape != (3, 3):
        return None
    s_h, in_h = _score_h(H, p1, p2, sigma)
    s_f, _ = _score_f(F, p1, p2, sigma)
    ratio = s_h / (s_h + s_f) if s_h + s_f > 0 else 0.0
    candidates: list[tuple[np.ndarray, np.ndarray]] = []
    if ratio > 0.45:
        model, inliers = "H", in_h
        _, Rs, ts, _ = cv2.decomposeHomographyMat(H, K)
        candidates = [(R, t.reshape(3)) for R, t in zip(Rs, ts, strict=True)]
    else:
        model = "F"
        E, mask = cv2.findEssentialMat(
            p1, p2, K, cv2.USAC_ACCURATE, 0.999, sigma * np.sqrt(CHI2_1DOF)
        )
        if E is None or E.shape != (3, 3):
            return None
        inliers = mask.ravel() > 0
        _, R, t, _ = cv2.recoverPose(E, p1[inliers], p2[inliers], K)
        candidates = [(R, t.reshape(3))]
    best = None
    for R, t in candidates:
        if np.linalg.norm(t) < 1e-9:  # no translation: nothing to triangulate
            continue
        t = t / np.linalg.norm(t)
        X, good, parallax = _triangulate(K, R, t, p1, p2, min_parallax_deg)
        good &= inliers
        if best is None or good.sum() > best[3].sum():
            best = (R, t, X, good, parallax)
    if best is None:
        return None
    R, t, X, good, parallax = best
    if good.sum() < min_points or parallax < min_parallax_deg:
        return None
    scale = 1.0 / np.median(X[good, 2])
    return Initialisation(
        R, t * scale, X[good] * scale, np.flatnonzero(good), model, ratio, parallax
    )
