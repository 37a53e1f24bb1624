"""Small pose helpers: 4×4 rigid transforms and projection."""

import cv2
import numpy as np

CHI2_2DOF = 5.991  # 95 % of χ² with 2 degrees of freedom, ORB-SLAM's reprojection gate


def invert(T: np.ndarray) -> np.ndarray:
    """Inverse of a 4×4 rigid transform."""
    out = np.eye(4)
    R, t = T[:3, :3], T[:3, 3]
    out[:3, :3], out[:3, 3] = R.T, -R.T @ t
    return out


def rigid(T: np.ndarray) -> np.ndarray:
    """``T`` with its rotation projected back onto SO(3) (the nearest rotation, by SVD):
    a pose corrected again and again by products of transforms keeps its rotation a
    rotation (a correction computed with :func:`invert`, which assumes one, otherwise
    doubles any error of orthogonality each time)."""
    out = np.array(T, np.float64, copy=True)
    U, _, Vt = np.linalg.svd(out[:3, :3])
    if np.linalg.det(U @ Vt) < 0:
        U[:, -1] *= -1
    out[:3, :3] = U @ Vt
    return out


def to_rvec(T_cw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    rvec, _ = cv2.Rodrigues(T_cw[:3, :3])
    return rvec, T_cw[:3, 3:4].copy()


def from_rvec(rvec: np.ndarray, tvec: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], _ = cv2.Rodrigues(rvec)
    T[:3, 3] = tvec.ravel()
    return T


def project(T_cw: np.ndarray, points_w: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels ``(N, 2)`` and depths ``(N,)`` of world points seen from pose ``T_cw``."""
    pc = points_w @ T_cw[:3, :3].T + T_cw[:3, 3]
    z = pc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([K[0, 0] * pc[:, 0] / z + K[0, 2], K[1, 1] * pc[:, 1] / z + K[1, 2]], 1)
    return uv, z
