"""From the odometry's camera frame to what an autopilot consumes.

The odometry's world frame is the first camera frame (x right, y down, z forward). The
local NED frame sent to the autopilot is the body frame at that first pose (x forward,
y right, z down), reached through the camera-to-body rotation ``R_bc`` (``p_body = R_bc
p_cam``); the camera is taken to sit at the body origin and the vehicle to start level.
"""

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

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


def _rpy(R: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw (ZYX) of a rotation."""
    return np.array(
        [
            np.arctan2(R[2, 1], R[2, 2]),
            -np.arcsin(np.clip(R[2, 0], -1.0, 1.0)),
            np.arctan2(R[1, 0], R[0, 0]),
        ]
    )


def _body_attitude(T_wc: np.ndarray, R_bc: np.ndarray) -> np.ndarray:
    """The body's rotation in the local frame (the body frame at the first pose) of a
    camera-to-world pose: the camera's, carried to body axes on both sides."""
    return R_bc @ T_wc[:3, :3] @ R_bc.T


def camera_to_ned(T_wc: np.ndarray, R_bc: np.ndarray = CAMERA_TO_BODY["forward"]) -> PoseOutput:
    """The body pose in local NED of a camera-to-world pose ``T_wc (4, 4)``."""
    return PoseOutput(R_bc @ T_wc[:3, 3], _rpy(_body_attitude(T_wc, R_bc)))


def gravity_in_camera(
    roll: float, pitch: float, R_bc: np.ndarray = CAMERA_TO_BODY["forward"]
) -> np.ndarray:
    """Where gravity points in the camera's axes (unit, 3,) for the body's ``roll`` and
    ``pitch`` (rad, ZYX, as MAVLink's ``ATTITUDE``): NED's down in body FRD axes, carried
    to the camera's through ``R_bc``. Yaw does not enter."""
    cr, sr, cp, sp = np.cos(roll), np.sin(roll), np.cos(pitch), np.sin(pitch)
    return R_bc.T @ np.array([-sp, sr * cp, cr * cp])


@dataclass(frozen=True)
class OdometryOutput:
    """MAVLink ``ODOMETRY`` fields: position (m) in the local FRD frame (the body frame at
    the first pose), attitude quaternion (w, x, y, z) of the body in it, and the body's
    linear (m/s) and angular (rad/s) velocity in its own FRD axes (NaN: unknown)."""

    position: np.ndarray
    quaternion: np.ndarray
    velocity: np.ndarray
    rates: np.ndarray


def camera_to_odometry(
    T_wc: np.ndarray,
    velocity: np.ndarray | None,
    R_bc: np.ndarray = CAMERA_TO_BODY["forward"],
    scale: float = 1.0,
) -> OdometryOutput:
    """``ODOMETRY`` fields of a camera-to-world pose ``T_wc`` (its translation already in
    metres) and the camera's world-frame velocity (6,: linear in map units per second,
    scaled by ``scale``, then angular; None: unknown). The body axes are the camera's
    through ``R_bc``, so the body velocity is ``R_bc R_wcᵀ v`` and likewise the rates."""
    x, y, z, w = Rotation.from_matrix(_body_attitude(T_wc, R_bc)).as_quat()
    if velocity is None:
        v = omega = np.full(3, np.nan)
    else:
        to_body = R_bc @ T_wc[:3, :3].T
        v = to_body @ (scale * np.asarray(velocity[:3], np.float64))
        omega = to_body @ np.asarray(velocity[3:], np.float64)
    return OdometryOutput(R_bc @ T_wc[:3, 3], np.array([w, x, y, z]), v, omega)


def covariance(
    cov: np.ndarray,
    T_wc: np.ndarray,
    R_bc: np.ndarray = CAMERA_TO_BODY["forward"],
    scale: float = 1.0,
) -> list[float]:
    """MAVLink's 21-value upper triangle (row-major) of the pose covariance in local NED
    (x y z roll pitch yaw), from the odometry's 6×6 ``cov`` of (camera centre, world-frame
    rotation) at pose ``T_wc``: the position block rotated by ``R_bc`` and scaled by
    ``scale``², the rotation block carried to roll, pitch and yaw through the Jacobian of
    the ZYX angles (by central differences), cross terms included. Non-finite input (a
    pose without a covariance) gives MAVLink's "unknown": NaN in the first value."""
    cov = np.asarray(cov, np.float64)
    if cov.shape != (6, 6) or not np.all(np.isfinite(cov)):
        return [float("nan")] + [0.0] * 20
    R = _body_attitude(T_wc, R_bc)
    h = 1e-6
    turns = Rotation.from_rotvec(h * np.eye(3)).as_matrix()  # about world x, y, z; .T undoes
    J_rot = np.column_stack([(_rpy(D @ R) - _rpy(D.T @ R)) / (2 * h) for D in turns])
    J = np.zeros((6, 6))
    J[:3, :3] = scale * R_bc
    J[3:, 3:] = J_rot @ R_bc
    out = J @ cov @ J.T
    return [float(out[i, j]) for i in range(6) for j in range(i, 6)]


def udp_text(T_wc: np.ndarray, scale: float = 1.0) -> str:
    """The thesis' Appendix B datagram: camera ``x``, ``z``, ``-y`` (an ENU-style order for
    MAVROS' vision pose topic), ``%f`` formatted, space separated."""
    x, y, z = T_wc[:3, 3] * scale
    return f"{x:f} {z:f} {-y:f}"
