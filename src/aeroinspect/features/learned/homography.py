"""Random homographies for self-supervised keypoint training and evaluation: the image
corners each moved by up to a share of the image size, composed with a rotation and a
scale about the centre."""

import cv2
import numpy as np


def random_homography(
    rng: np.random.Generator,
    size: tuple[int, int],
    shift: float = 0.15,
    max_angle: float = np.pi / 6,
    scale: tuple[float, float] = (0.8, 1.2),
) -> np.ndarray:
    """A ``(3, 3)`` homography mapping pixels of a ``size = (w, h)`` image into its warp:
    rotation by up to ``max_angle`` and a scale in ``scale`` about the centre, then each
    corner moved by up to ``shift`` × the image size."""
    w, h = size
    corners = np.array([[0, 0], [w, 0], [w, h], [0, h]], np.float64)
    centre = np.array([w / 2, h / 2])
    a = rng.uniform(-max_angle, max_angle)
    s = rng.uniform(*scale)
    R = s * np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    moved = (corners - centre) @ R.T + centre
    moved += rng.uniform(-shift, shift, (4, 2)) * np.array([w, h])
    return cv2.getPerspectiveTransform(corners.astype(np.float32), moved.astype(np.float32))


def warp_image(image: np.ndarray, H: np.ndarray, size: tuple[int, int] | None = None) -> np.ndarray:
    """``image`` warped by ``H`` into an image of ``size`` (default: the same), zeros outside."""
    w, h = size or (image.shape[1], image.shape[0])
    return cv2.warpPerspective(image, H, (w, h), flags=cv2.INTER_LINEAR, borderValue=0)


def warp_points(xy: np.ndarray, H: np.ndarray) -> np.ndarray:
    """Pixels ``(N, 2)`` mapped by ``H``."""
    if len(xy) == 0:
        return np.zeros((0, 2))
    p = np.column_stack([xy, np.ones(len(xy))]) @ H.T
    return p[:, :2] / p[:, 2:3]


def inside(xy: np.ndarray, size: tuple[int, int], margin: float = 0.0) -> np.ndarray:
    w, h = size
    return (
        (xy[:, 0] >= margin) & (xy[:, 0] <= w - 1 - margin)
        & (xy[:, 1] >= margin) & (xy[:, 1] <= h - 1 - margin)
    )  # fmt: skip
