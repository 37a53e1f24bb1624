"""Pose-only optimisation with stereo constraints and a covariance (ORB-SLAM's
Optimizer::PoseOptimization, written as a small Gauss–Newton in NumPy).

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

import numpy as np
from scipy.spatial.transform import Rotation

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


def _skew(v: np.ndarray) -> np.ndarray:
    """``(N, 3)`` → ``(N, 3, 3)`` cross-product matrices."""
    out = np.zeros((len(v), 3, 3))
    out[:, 0, 1], out[:, 0, 2] = -v[:, 2], v[:, 1]
    out[:, 1, 0], out[:, 1, 2] = v[:, 2], -v[:, 0]
    out[:, 2, 0], out[:, 2, 1] = -v[:, 1], v[:, 0]
    return out


def _residuals(
    R_wc: np.ndarray,
    c: np.ndarray,
    X: np.ndarray,
    obs: np.ndarray,
    stereo: np.ndarray,
    K: np.ndarray,
    bf: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Residuals ``(N, 3)`` (third column 0 without stereo), Jacobians ``(N, 3, 6)`` in
    (δθ, δc) and the depth of each point in the camera."""
    fx, fy, cx, cy = K[0, 0], K[1, 1], K[0, 2], K[1, 2]
    d = X - c
    pc = d @ R_wc  # R_wc^T (X - c), row-wise
    x, y, z = pc[:, 0], pc[:, 1], pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        iz = 1.0 / z
        pred = np.stack([fx * x * iz + cx, fy * y * iz + cy, fx * x * iz + cx - bf * iz], 1)
        J_proj = np.zeros((len(X), 3, 3))
        J_proj[:, 0, 0], J_proj[:, 0, 2] = fx * iz, -fx * x * iz**2
        J_proj[:, 1, 1], J_proj[:, 1, 2] = fy * iz, -fy * y * iz**2
        J_proj[:, 2, 0], J_proj[:, 2, 2] = fx * iz, -(fx * x - bf) * iz**2
    r = obs - pred
    r[~stereo, 2] = 0.0
    J_proj[~stereo, 2] = 0.0
    Rt = R_wc.T
    J_pose = np.concatenate(
        [np.einsum("ij,njk->nik", Rt, _skew(d)), np.broadcast_to(-Rt, (len(X), 3, 3))], axis=2
    )
    # residual = obs − pred, so its Jacobian is −∂pred
    return r, -np.einsum("nij,njk->nik", J_proj, J_pose), z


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
    inlier = np.ones(n, bool)
    chi2 = np.zeros(n)
    for k in range(rounds):
        robust = k < 2
        for _ in range(iterations):
            r, J, z = _residuals(R_wc, c, points_w, obs, stereo, K, bf)
            r, J = r * w_sigma[:, None], J * w_sigma[:, None, None]
            e2 = np.sum(r**2, axis=1)
            use = inlier & (z > 0) & np.isfinite(e2)
            if use.sum() < 6:
                break
            w = np.ones(n)
            if robust:
                delta = np.sqrt(gate)
                e = np.sqrt(e2)
                w = np.where(e > delta, delta / np.maximum(e, 1e-12), 1.0)
            w = w * use
            H = np.einsum("n,nij,nik->jk", w, J, J)
            g = np.einsum("n,nij,ni->j", w, J, r)
            try:
                step = -np.linalg.solve(H + 1e-9 * np.eye(6), g)
            except np.linalg.LinAlgError:
                break
            R_wc = Rotation.from_rotvec(step[:3]).as_matrix() @ R_wc
            c = c + step[3:]
            if np.linalg.norm(step) < 1e-8:
                break
        r, J, z = _residuals(R_wc, c, points_w, obs, stereo, K, bf)
        chi2 = np.sum((r * w_sigma[:, None]) ** 2, axis=1)
        inlier = (z > 0) & np.isfinite(chi2) & (chi2 < gate)
        if inlier.sum() < 6:
            break
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R_wc.T, -R_wc.T @ c
    m = int(np.sum(np.where(stereo, 3, 2)[inlier]))
    total = float(chi2[inlier].sum())
    cov = _covariance(J[inlier] * w_sigma[inlier, None, None], m, total)
    return PoseEstimate(T, inlier, cov, total)


def _covariance(J: np.ndarray, m: int, chi2: float) -> np.ndarray:
    """(c, θ)-ordered covariance from the σ-weighted Jacobians ``(M, 3, 6)`` of the inliers
    at the final pose; infinite where fewer than 6 inliers make it undefined."""
    if len(J) < 6 or m <= 6:
        return np.full((6, 6), np.inf)
    H = np.einsum("nij,nik->jk", J, J)
    try:
        cov = np.linalg.inv(H) * max(1.0, chi2 / (m - 6))
    except np.linalg.LinAlgError:
        return np.full((6, 6), np.inf)
    order = [3, 4, 5, 0, 1, 2]  # (δc, δθ): position first, as MAVLink orders it
    return cov[np.ix_(order, order)]
