"""Pose-only optimisation with stereo constraints and a covariance (ORB-SLAM's
Optimizer::PoseOptimization, written as a small Gauss–Newton whose
normal equations a numba kernel accumulates).

The camera pose is optimised over matches of map points to keypoints. A keypoint with a
*close* stereo match (depth under the rig's close-depth limit, ORB-SLAM's 40 baselines)
constrains the pose in three coordinates (u, v and the right-image column u_r); every other
match is a bearing only (u, v). Each residual is divided by the keypoint's scale (its
octave's σ). Four rounds of up to ten iterations: Huber-weighted in the first two, plain
least squares in the last two; after each round every match is re-classified by a χ² test
at 95 % (5.991 for two coordinates, 7.815 for three), so an outlier can come back.

The perturbation is ``R_wc ← Exp(δθ)·R_wc``, ``c ← c + δc`` (world-frame rotation, camera
centre), so the inverse of the final normal matrix is directly the 6×6 covariance of
(δθ, δc) in the world frame. It is scaled by the a-posteriori variance factor
(χ²/(m − 6), floored at 1: a good fit does not shrink it below the keypoint σ).
"""

from dataclasses import dataclass

import numba as nb
import numpy as np

from aeroinspect.slam.geometry import CHI2_2DOF

CHI2_3DOF = 7.815


@dataclass(frozen=True)
class PoseEstimate:
    """``T_cw (4, 4)``; ``inlier (N,)`` bool over the matches; ``covariance (6, 6)`` of
    (camera centre x y z, world-frame rotation x y z) in m² and rad²; χ² of the inliers."""

    T_cw: np.ndarray
    inlier: np.ndarray
    covariance: np.ndarray
    chi2: float

    @property
    def inliers(self) -> int:
        return int(self.inlier.sum())


@nb.njit(cache=True, nogil=True, inline="always")
def residual_jacobian(R, c, X, meas, stereo, ws, K, bf, J, r, a, jacobian=True):
    """One observation of world point ``X`` by the camera (R = R_wc, centre c): its
    σ-weighted residual ``r`` (observation − prediction, ×``ws``; u, v and, if
    ``stereo``, the right column) and in ``J (3, 9)`` its Jacobian in (δθ, δc, δX);
    returns the depth (≤ 0: behind the camera, ``r`` and ``J`` not written). ``a (3, 3)``
    is scratch; ``jacobian`` False leaves ``J`` alone (the residual only). With
    p = Rᵀ(X − c): ∂p/∂δθ = [p]ₓRᵀ, ∂p/∂δc = −Rᵀ and ∂p/∂X = Rᵀ, so a row ``a`` of the
    projection's Jacobian in p gives (R(a × p), −R a, R a), and the residual's Jacobian
    is −ws times that."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    d0, d1, d2 = X[0] - c[0], X[1] - c[1], X[2] - c[2]
    px = R[0, 0] * d0 + R[1, 0] * d1 + R[2, 0] * d2
    py = R[0, 1] * d0 + R[1, 1] * d1 + R[2, 1] * d2
    pz = R[0, 2] * d0 + R[1, 2] * d1 + R[2, 2] * d2
    if not pz > 0.0:
        return pz
    iz = 1.0 / pz
    u = fx * px * iz + cx
    r[0] = (meas[0] - u) * ws
    r[1] = (meas[1] - (fy * py * iz + cy)) * ws
    r[2] = (meas[2] - (u - bf * iz)) * ws if stereo else 0.0
    if not jacobian:
        return pz
    a[0, 0], a[0, 1], a[0, 2] = fx * iz, 0.0, -fx * px * iz * iz
    a[1, 0], a[1, 1], a[1, 2] = 0.0, fy * iz, -fy * py * iz * iz
    a[2, 0], a[2, 1], a[2, 2] = fx * iz, 0.0, -(fx * px - bf) * iz * iz
    for k in range(3 if stereo else 2):
        q0 = a[k, 1] * pz - a[k, 2] * py
        q1 = a[k, 2] * px - a[k, 0] * pz
        q2 = a[k, 0] * py - a[k, 1] * px
        for j in range(3):
            ra = R[j, 0] * a[k, 0] + R[j, 1] * a[k, 1] + R[j, 2] * a[k, 2]
            J[k, j] = -ws * (R[j, 0] * q0 + R[j, 1] * q1 + R[j, 2] * q2)
            J[k, 3 + j] = ws * ra
            J[k, 6 + j] = -ws * ra
    return pz


@nb.njit(cache=True, nogil=True)
def _linearise(
    R_wc: np.ndarray,
    c: np.ndarray,
    X: np.ndarray,
    obs: np.ndarray,
    stereo: np.ndarray,
    w_sigma: np.ndarray,
    K: np.ndarray,
    bf: float,
    use: np.ndarray,
    huber: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """The σ-weighted normal equations ``H (6, 6)``, ``g (6,)`` in (δθ, δc) over the
    matches flagged ``use`` (Huber-weighted where ``huber`` > 0, its threshold), and for
    every match its χ² (inf behind the camera) and depth; and how many matches entered
    (:func:`residual_jacobian` for each)."""
    n = X.shape[0]
    H = np.zeros((6, 6))
    g = np.zeros(6)
    chi2 = np.empty(n)
    depth = np.empty(n)
    J = np.empty((3, 9))
    r = np.zeros(3)
    a = np.empty((3, 3))
    used = 0
    for i in range(n):
        pz = residual_jacobian(
            R_wc, c, X[i], obs[i], stereo[i], w_sigma[i], K, bf, J, r, a, bool(use[i])
        )
        depth[i] = pz
        if not pz > 0.0:
            chi2[i] = np.inf
            continue
        e2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
        chi2[i] = e2
        if not use[i] or not np.isfinite(e2):
            continue
        used += 1
        w = 1.0
        if huber[i] > 0.0:
            e = np.sqrt(e2)
            if e > huber[i]:
                w = huber[i] / e
        for k in range(3 if stereo[i] else 2):
            for j in range(6):
                g[j] += w * J[k, j] * r[k]
                for h in range(j, 6):
                    H[j, h] += w * J[k, j] * J[k, h]
    for j in range(6):
        for h in range(j):
            H[j, h] = H[h, j]
    return H, g, chi2, depth, used


@nb.njit(cache=True, nogil=True)
def exp_so3(w: np.ndarray) -> np.ndarray:
    """Rodrigues: the rotation matrix of the rotation vector ``w``."""
    t = np.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    W = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if t < 1e-10:
        return np.eye(3) + W
    return np.eye(3) + (np.sin(t) / t) * W + ((1.0 - np.cos(t)) / (t * t)) * (W @ W)


@nb.njit(cache=True, nogil=True)
def cholesky_solve(A: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, bool]:
    """x = A⁻¹b for a symmetric positive-definite A; False where A is not."""
    n = A.shape[0]
    L = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                if not s > 0.0:
                    return b, False
                L[i, i] = np.sqrt(s)
            else:
                L[i, j] = s / L[j, j]
    y = np.empty(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * y[k]
        y[i] = s / L[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= L[k, i] * x[k]
        x[i] = s / L[i, i]
    return x, True


@nb.njit(cache=True, nogil=True)
def _gauss_newton(
    R_wc: np.ndarray, c: np.ndarray, points_w: np.ndarray, obs: np.ndarray,
    stereo: np.ndarray, w_sigma: np.ndarray, K: np.ndarray, bf: float, gate: np.ndarray,
    rounds: int, iterations: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """The rounds of the module notes, compiled whole: the pose (R_wc, c), the inlier
    flags and every match's χ² at it."""
    n = points_w.shape[0]
    inlier = np.ones(n, np.bool_)
    huber = np.sqrt(gate)
    none = np.zeros(n)
    damping = 1e-9 * np.eye(6)
    chi2 = np.full(n, np.inf)
    for k in range(rounds):
        robust = huber if k < 2 else none
        for _ in range(iterations):
            H, g, _, _, used = _linearise(
                R_wc, c, points_w, obs, stereo, w_sigma, K, bf, inlier, robust
            )
            if used < 6:
                break
            step, solved = cholesky_solve(H + damping, -g)
            if not solved:
                break
            R_wc = exp_so3(step[:3]) @ R_wc
            c = c + step[3:]
            if np.sqrt(np.sum(step * step)) < 1e-8:
                break
        _, _, chi2, z, _ = _linearise(
            R_wc, c, points_w, obs, stereo, w_sigma, K, bf, np.zeros(n, np.bool_), none
        )
        inlier = (z > 0) & np.isfinite(chi2) & (chi2 < gate)
        if inlier.sum() < 6:
            break
    return R_wc, c, inlier, chi2


def optimise_pose(
    T_cw: np.ndarray,
    points_w: np.ndarray,
    pixels: np.ndarray,
    sigma: np.ndarray,
    K: np.ndarray,
    u_right: np.ndarray | None = None,
    bf: float = 0.0,
    rounds: int = 4,
    iterations: int = 10,
) -> PoseEstimate:
    """Optimise ``T_cw`` over matches: world points ``(N, 3)``, pixels ``(N, 2)``, σ
    ``(N,)`` (px at the keypoint's octave) and, for close stereo keypoints, the right
    column ``u_right (N,)`` (NaN elsewhere) with ``bf`` = fx·baseline."""
    n = len(points_w)
    stereo = np.zeros(n, bool) if u_right is None else np.isfinite(u_right)
    right = np.zeros(n) if u_right is None else np.where(stereo, u_right, 0.0)
    obs = np.column_stack([pixels, right])
    w_sigma = 1.0 / np.asarray(sigma, np.float64)
    gate = np.where(stereo, CHI2_3DOF, CHI2_2DOF)
    R_wc, c = T_cw[:3, :3].T.copy(), -T_cw[:3, :3].T @ T_cw[:3, 3]
    args = (points_w, obs, stereo, w_sigma, K, float(bf))
    R_wc, c, inlier, chi2 = _gauss_newton(R_wc, c, *args, gate, rounds, iterations)
    none = np.zeros(n)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R_wc.T, -R_wc.T @ c
    m = int(np.sum(np.where(stereo, 3, 2)[inlier]))
    total = float(chi2[inlier].sum())
    H, _, _, _, used = _linearise(R_wc, c, *args, inlier, none)
    return PoseEstimate(T, inlier, _covariance(H, used, m, total), total)


def _covariance(H: np.ndarray, used: int, m: int, chi2: float) -> np.ndarray:
    """(c, θ)-ordered covariance from the σ-weighted normal matrix of the ``used``
    inliers at the final pose (``m`` residuals, their χ² sum); infinite where fewer than 6
    inliers make it undefined."""
    if used < 6 or m <= 6:
        return np.full((6, 6), np.inf)
    try:
        cov = np.linalg.inv(H) * max(1.0, chi2 / (m - 6))
    except np.linalg.LinAlgError:
        return np.full((6, 6), np.inf)
    order = [3, 4, 5, 0, 1, 2]  # (δc, δθ): position first, as MAVLink orders it
    return cov[np.ix_(order, order)]
