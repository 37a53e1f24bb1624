"""From the odometry's camera frame to what an autopilot consumes.

The odometry's world frame is the first camera frame (x right, y down, z forward). The
local NED frame sent to the autopilot is the body frame at that first pose (x forward,
y right, z down), reached through the camera-to-body rotation ``R_bc`` (``p_body = R_bc
p_cam``); the camera is taken to sit at the body origin and the vehicle to start level.
"""

from dataclasses import dataclass

import numpy as np

from aeroinspect.errors import ConfigError

CAMERA_TO_BODY: dict[str, np.ndarray] = {
    # optical axis along body x, image right along body y, image down along body z
    "forward": np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
    # optical axis along body z (down), image right along body y, image top towards the nose
    "down": np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]),
}


def parse_rotation(text: str) -> np.ndarray:
    """A named mounting (``forward``, ``down``) or nine numbers (row-major ``R_bc``)."""
    if text in CAMERA_TO_BODY:
        return CAMERA_TO_BODY[text]
    try:
        R = np.array([float(v) for v in text.replace(",", " ").split()]).reshape(3, 3)
    except ValueError:
        raise ConfigError(
            f"camera-to-body {text!r}: give {' or '.join(CAMERA_TO_BODY)} or 9 numbers"
        ) from None
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0:
        raise ConfigError(f"camera-to-body {text!r} is not a rotation matrix")
    return R


@dataclass(frozen=True)
class PoseOutput:
    """Position (m) in local NED and roll, pitch, yaw (rad, ZYX) of the body."""

    position: np.ndarray
    rpy: np.ndarray


def camera_to_ned(T_wc: np.ndarray, R_bc: np.ndarray = CAMERA_TO_BODY["forward"]) -> PoseOutput:
    """The body pose in local NED of a camera-to-world pose ``T_wc (4, 4)``."""
    R = R_bc @ T_wc[:3, :3] @ R_bc.T
    roll = np.arctan2(R[2, 1], R[2, 2])
    pitch = -np.arcsin(np.clip(R[2, 0], -1.0, 1.0))
    yaw = np.arctan2(R[1, 0], R[0, 0])
    return PoseOutput(R_bc @ T_wc[:3, 3], np.array([roll, pitch, yaw]))


def covariance(
    inliers: int, sigma_position: float = 0.02, sigma_angle: float = 0.01, reference: int = 100
) -> list[float]:
    """MAVLink's 21-value upper triangle (row-major) of a diagonal 6×6 pose covariance
    (x y z roll pitch yaw). The standard deviations are ``sigma_*`` at ``reference``
    inliers and grow as 1/√inliers below and above it, as a least-squares pose's would."""
    scale = reference / max(inliers, 1)
    diag = [sigma_position**2 * scale] * 3 + [sigma_angle**2 * scale] * 3
    return [diag[i] if i == j else 0.0 for i in range(6) for j in range(i, 6)]


def udp_text(T_wc: np.ndarray, scale: float = 1.0) -> str:
    """The thesis' Appendix B datagram: camera ``x``, ``z``, ``-y`` (an ENU-style order for
    MAVROS' vision pose topic), ``%f`` formatted, space separated."""
    x, y, z = T_wc[:3, 3] * scale
    return f"{x:f} {z:f} {-y:f}"
