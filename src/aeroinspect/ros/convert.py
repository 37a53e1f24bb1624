"""Between ROS messages and the arrays aeroinspect works on, without ``cv_bridge`` and
without importing rospy (the message objects come in duck-typed: their fields are read),
and from the odometry's frames to ROS's.

Frames (REP-103, REP-105, MAVROS): the odometry's world frame is the first camera frame;
the local frame sent to an autopilot over MAVLink is the body frame at the first pose taken
as NED (x forward, y right, z down: :mod:`aeroinspect.link.frames`). ROS and MAVROS want
ENU and a FLU body (x forward, y left, z up); MAVROS turns an ENU pose into NED by swapping
x and y and negating z, and a FLU body into FRD by turning it half round x. So the pose
published here is the one whose MAVROS conversion is exactly what the MAVLink link sends.
"""

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from aeroinspect.camera import CameraRig, PinholeCamera
from aeroinspect.errors import InputError
from aeroinspect.link.frames import CAMERA_TO_BODY

NED_TO_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
FRD_TO_FLU = np.diag([1.0, -1.0, -1.0])  # (its own inverse, as NED_TO_ENU is)

# encoding → (dtype, channels, OpenCV conversion to BGR or None for grey / already BGR)
ENCODINGS: dict[str, tuple[type, int, int | None]] = {
    "mono8": (np.uint8, 1, None), "8UC1": (np.uint8, 1, None),
    "mono16": (np.uint16, 1, None), "16UC1": (np.uint16, 1, None),
    "bgr8": (np.uint8, 3, None), "8UC3": (np.uint8, 3, None),
    "rgb8": (np.uint8, 3, cv2.COLOR_RGB2BGR),
    "bgra8": (np.uint8, 4, cv2.COLOR_BGRA2BGR), "rgba8": (np.uint8, 4, cv2.COLOR_RGBA2BGR),
    "bayer_rggb8": (np.uint8, 1, cv2.COLOR_BayerBG2BGR),
    "bayer_bggr8": (np.uint8, 1, cv2.COLOR_BayerRG2BGR),
    "bayer_gbrg8": (np.uint8, 1, cv2.COLOR_BayerGR2BGR),
    "bayer_grbg8": (np.uint8, 1, cv2.COLOR_BayerGB2BGR),
}  # fmt: skip


def image_array(msg, where: str) -> np.ndarray:
    """A ``sensor_msgs/Image`` as aeroinspect's frames are: grey ``(H, W)`` or BGR
    ``(H, W, 3)`` uint8 (16-bit images keep their top 8 bits; Bayer is demosaiced). An
    encoding it cannot read, or data shorter than its rows, is an :class:`InputError`
    naming ``where``."""
    enc = str(msg.encoding)
    if enc not in ENCODINGS:
        raise InputError(
            f"{where}: image encoding {enc!r} is not supported (one of {', '.join(ENCODINGS)})"
        )
    dtype, channels, code = ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    item = np.dtype(dtype).itemsize
    row = w * channels * item
    data = bytes(msg.data)
    if h <= 0 or w <= 0 or step < row or len(data) < step * h:
        raise InputError(
            f"{where}: a {w}×{h} {enc} image needs {h} rows of ≥ {row} bytes; got step "
            f"{step} and {len(data)} bytes"
        )
    rows = np.frombuffer(data, np.uint8, count=step * h).reshape(h, step)[:, :row]
    big = bool(msg.is_bigendian)
    arr = np.ascontiguousarray(rows).view(np.dtype(dtype).newbyteorder(">" if big else "<"))
    arr = arr.reshape(h, w, channels) if channels > 1 else arr.reshape(h, w)
    if item == 2:
        arr = (arr >> 8).astype(np.uint8)
    arr = np.ascontiguousarray(arr, dtype=np.uint8)
    return cv2.cvtColor(arr, code) if code is not None else arr


def compressed_array(msg, where: str) -> np.ndarray:
    """A ``sensor_msgs/CompressedImage`` (JPEG, PNG) as grey or BGR uint8."""
    image = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise InputError(f"{where}: a {msg.format!r} compressed image that does not decode")
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    if image.ndim == 3 and image.shape[2] == 4:
        image = cv2.cvtColor(image, cv2.COLOR_BGRA2BGR)
    return image


def fill_image(msg, image: np.ndarray) -> None:
    """Fill a ``sensor_msgs/Image`` from grey (mono8) or BGR (bgr8) uint8."""
    msg.height, msg.width = image.shape[:2]
    msg.encoding = "mono8" if image.ndim == 2 else "bgr8"
    msg.is_bigendian = 0
    msg.step = image.shape[1] * (1 if image.ndim == 2 else 3)
    msg.data = np.ascontiguousarray(image, np.uint8).tobytes()


def _camera(info, where: str) -> tuple[PinholeCamera, np.ndarray, np.ndarray]:
    """The camera (its K and D), rectification R and projection P of a ``CameraInfo``."""
    K = np.asarray(info.K, np.float64).reshape(3, 3)
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise InputError(f"{where}: camera_info has no intrinsics (K = {K.ravel().tolist()})")
    model = str(info.distortion_model or "plumb_bob")
    D = [float(v) for v in info.D]
    if model not in ("plumb_bob", "rational_polynomial") or (D and len(D) not in (4, 5, 8)):
        raise InputError(f"{where}: distortion model {model!r} with {len(D)} values is not "
                         "supported (plumb_bob: k1 k2 p1 p2 k3)")  # fmt: skip
    D = (D + [0.0] * 4)[:5] if D else [0.0] * 4
    if len(D) == 5 and D[4] == 0.0:  # k3 = 0: the four-value model, as a CAM.yaml gives it
        D = D[:4]
    size = (int(info.width), int(info.height))
    cam = PinholeCamera(float(K[0, 0]), float(K[1, 1]), float(K[0, 2]), float(K[1, 2]), size,
                        tuple(D))  # fmt: skip
    R = np.asarray(info.R, np.float64).reshape(3, 3)
    if not np.any(R):
        R = np.eye(3)
    return cam, R, np.asarray(info.P, np.float64).reshape(3, 4)


def rig_from_camera_info(left, right=None, rate: float | None = None) -> CameraRig:
    """A rig from the ``CameraInfo`` of one camera or a stereo pair, as ROS's stereo
    calibration writes them: the right camera's pose from the two rectifying rotations
    and the baseline in the right projection (P[0, 3] = −fx′ · B):
    ``T_right_left = [R₂ᵀ R₁ | −R₂ᵀ (B, 0, 0)]``."""
    cam0, R1, _ = _camera(left, "left camera_info")
    if right is None:
        return CameraRig(cam0, rate)
    cam1, R2, P2 = _camera(right, "right camera_info")
    if cam1.size != cam0.size:
        raise InputError(f"camera_info: the right camera's {cam1.size} differs from the "
                         f"left's {cam0.size}")  # fmt: skip
    if P2[0, 0] <= 0 or P2[0, 3] >= 0:
        raise InputError(
            f"right camera_info: P[0, 3] = {P2[0, 3]:g} gives no baseline (expected −fx·B < 0)"
        )
    baseline = -P2[0, 3] / P2[0, 0]
    T = np.eye(4)
    T[:3, :3] = R2.T @ R1
    T[:3, 3] = -R2.T @ np.array([baseline, 0.0, 0.0])
    return CameraRig(cam0, rate, cam1, T)


def check_size(rig: CameraRig, image: np.ndarray, where: str) -> None:
    """A frame whose size contradicts the calibration's is an :class:`InputError`."""
    h, w = image.shape[:2]
    if (w, h) != tuple(rig.left.size):
        raise InputError(
            f"{where}: a {w}×{h} image, but the calibration is for {rig.left.size[0]}×"
            f"{rig.left.size[1]}"
        )


def body_pose_enu(T_wc: np.ndarray, R_bc: np.ndarray = CAMERA_TO_BODY["forward"]) -> np.ndarray:
    """The FLU body's 4×4 pose in the local ENU frame, of a metric camera-to-world pose
    (the camera at the body origin, as :func:`aeroinspect.link.frames.camera_to_ned`)."""
    T = np.eye(4)
    T[:3, :3] = NED_TO_ENU @ (R_bc @ T_wc[:3, :3] @ R_bc.T) @ FRD_TO_FLU
    T[:3, 3] = NED_TO_ENU @ (R_bc @ T_wc[:3, 3])
    return T


def camera_in_body(R_bc: np.ndarray = CAMERA_TO_BODY["forward"]) -> np.ndarray:
    """The static 4×4 pose of the camera's optical frame in the FLU ``base_link``."""
    T = np.eye(4)
    T[:3, :3] = FRD_TO_FLU @ R_bc
    return T


def pose_covariance_enu(
    cov: np.ndarray | None, R_bc: np.ndarray = CAMERA_TO_BODY["forward"], scale: float = 1.0
) -> list[float]:
    """ROS's 36-value row-major pose covariance (x y z, rotation about x y z; in the ENU
    frame) from the odometry's 6×6 (camera centre, world-frame rotation) one; position
    scaled by ``scale``². No covariance: ROS's "unknown", −1 in the first value."""
    if cov is None or np.shape(cov) != (6, 6) or not np.all(np.isfinite(cov)):
        return [-1.0] + [0.0] * 35
    A = NED_TO_ENU @ R_bc
    J = np.zeros((6, 6))
    J[:3, :3], J[3:, 3:] = scale * A, A
    return [float(v) for v in (J @ np.asarray(cov, np.float64) @ J.T).ravel()]


def body_twist(
    T_wc: np.ndarray,
    velocity: np.ndarray | None,
    R_bc: np.ndarray = CAMERA_TO_BODY["forward"],
    scale: float = 1.0,
) -> tuple[np.ndarray, np.ndarray] | None:
    """The FLU body's linear (m/s) and angular (rad/s) velocity in its own axes
    (``nav_msgs/Odometry``'s twist, in ``child_frame_id``) of the camera's world-frame
    velocity; None when unknown."""
    if velocity is None or not np.all(np.isfinite(velocity)):
        return None
    to_body = FRD_TO_FLU @ R_bc @ T_wc[:3, :3].T
    v = np.asarray(velocity, np.float64)
    return to_body @ (scale * v[:3]), to_body @ v[3:]


def quaternion_xyzw(R: np.ndarray) -> np.ndarray:
    return Rotation.from_matrix(R).as_quat()
