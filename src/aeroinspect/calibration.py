"""Checkerboard camera calibration (OpenCV): mono, and stereo with fixed intrinsics."""

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from aeroinspect.camera import CameraRig, PinholeCamera
from aeroinspect.errors import InputError

CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)


def board_points(inner: tuple[int, int], square: float) -> np.ndarray:
    """``(cols·rows, 3) float32`` inner-corner coordinates on the board (z = 0), row-major."""
    cols, rows = inner
    grid = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2) * square
    return np.column_stack([grid, np.zeros(len(grid))]).astype(np.float32)


def find_corners(grey: np.ndarray, inner: tuple[int, int]) -> np.ndarray | None:
    """Sub-pixel inner corners ``(N, 1, 2) float32`` of the board, or None if not found."""
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    found, corners = cv2.findChessboardCorners(grey, inner, flags=flags)
    if not found:
        return None
    return cv2.cornerSubPix(grey, corners, (5, 5), (-1, -1), CRITERIA)


@dataclass(frozen=True)
class Calibration:
    """The calibrated rig, the RMS reprojection error (px), per-view errors, the corners."""

    rig: CameraRig
    rms: float
    view_errors: np.ndarray
    corners: list[np.ndarray]
    used: list[int]


def _view_errors(objp, corners, rvecs, tvecs, K, D) -> np.ndarray:
    errors = []
    for c, r, t in zip(corners, rvecs, tvecs, strict=True):
        projected, _ = cv2.projectPoints(objp, r, t, K, D)
        errors.append(float(np.sqrt(np.mean(np.sum((projected - c) ** 2, axis=2)))))
    return np.array(errors)


def calibrate(
    images: Sequence[np.ndarray], inner: tuple[int, int], square: float, rate: float | None = None
) -> Calibration:
    """Intrinsics and radial-tangential distortion (k1 k2 p1 p2 k3) from board views."""
    if not images:
        raise InputError("no images to calibrate from")
    size = images[0].shape[1::-1]
    corners, used = [], []
    for i, image in enumerate(images):
        if image.shape[1::-1] != size:
            raise InputError(f"image {i} is {image.shape[1::-1]}, the first is {size}")
        found = find_corners(image, inner)
        if found is not None:
            corners.append(found)
            used.append(i)
    if len(corners) < 3:
        raise InputError(
            f"the {inner[0]}x{inner[1]} board was found in {len(corners)} of "
            f"{len(images)} images; at least 3 are needed"
        )
    objp = board_points(inner, square)
    rms, K, D, rvecs, tvecs = cv2.calibrateCamera(
        [objp] * len(corners), corners, size, None, None, criteria=CRITERIA
    )
    cam = PinholeCamera(
        float(K[0, 0]),
        float(K[1, 1]),
        float(K[0, 2]),
        float(K[1, 2]),
        (int(size[0]), int(size[1])),
        tuple(float(v) for v in D.ravel()[:5]),
    )
    return Calibration(
        CameraRig(cam, rate),
        float(rms),
        _view_errors(objp, corners, rvecs, tvecs, K, D),
        corners,
        used,
    )


def calibrate_stereo(
    left: Sequence[np.ndarray],
    right: Sequence[np.ndarray],
    inner: tuple[int, int],
    square: float,
    rate: float | None = None,
) -> tuple[Calibration, Calibration, float]:
    """Each camera alone, then their relative pose with intrinsics fixed. Returns the two
    calibrations (the left's rig carries the pair) and the stereo RMS error."""
    if len(left) != len(right):
        raise InputError(f"{len(left)} left but {len(right)} right images")
    cl, cr = calibrate(left, inner, square, rate), calibrate(right, inner, square, rate)
    both = sorted(set(cl.used) & set(cr.used))
    if len(both) < 3:
        raise InputError(f"the board was found in both images of only {len(both)} pairs")
    pl = [cl.corners[cl.used.index(i)] for i in both]
    pr = [cr.corners[cr.used.index(i)] for i in both]
    objp = board_points(inner, square)
    L, R = cl.rig.left, cr.rig.left
    rms, *_, Rm, T, _, _ = cv2.stereoCalibrate(
        [objp] * len(both),
        pl,
        pr,
        L.K,
        L.D,
        R.K,
        R.D,
        L.size,
        criteria=CRITERIA,
        flags=cv2.CALIB_FIX_INTRINSIC,
    )
    T_rl = np.eye(4)
    T_rl[:3, :3], T_rl[:3, 3] = Rm, T.ravel()
    rig = CameraRig(L, rate, R, T_rl)
    return Calibration(rig, cl.rms, cl.view_errors, cl.corners, cl.used), cr, float(rms)
