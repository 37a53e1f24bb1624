"""Image checks, histograms and the luminance round trip shared by every enhancer."""

from collections.abc import Callable

import cv2
import numpy as np

from aeroinspect.errors import InvalidImageError

GreyFn = Callable[[np.ndarray], np.ndarray]

LEVELS = np.arange(256, dtype=np.float64)


def check_image(image: object) -> np.ndarray:
    """Return ``image`` if it is an 8-bit grey ``(H, W)`` or BGR ``(H, W, 3)`` array.

    Raises:
        InvalidImageError: for anything else (not an array, empty, wrong dtype or shape).
    """
    if not isinstance(image, np.ndarray):
        raise InvalidImageError(f"expected a numpy array, got {type(image).__name__}")
    if image.size == 0:
        raise InvalidImageError(f"image is empty (shape {image.shape})")
    if image.dtype != np.uint8:
        raise InvalidImageError(
            f"image dtype is {image.dtype}, expected uint8: convert 16-bit or float images "
            "to 8 bits first"
        )
    if image.ndim == 2 or (image.ndim == 3 and image.shape[2] == 3):
        return image
    raise InvalidImageError(f"image shape {image.shape} is neither grey (H, W) nor BGR (H, W, 3)")


def histogram(grey: np.ndarray, row_step: int = 1) -> np.ndarray:
    """Counts of the 256 grey levels, ``(256,) float64``.

    ``row_step > 1`` counts every ``row_step``-th row only (a cheap estimate; no copy).
    """
    rows = grey if row_step == 1 else grey[::row_step]
    return cv2.calcHist([rows], [0], None, [256], [0, 256]).ravel().astype(np.float64)


def on_luminance(image: np.ndarray, fn: GreyFn) -> np.ndarray:
    """Apply a grey-to-grey function to ``image``: directly if grey, else to Y of YCrCb.

    Colour images keep their chroma (Cr, Cb) untouched; only luminance Y is enhanced.
    """
    image = check_image(image)
    if image.ndim == 2:
        return fn(image)
    ycrcb = cv2.cvtColor(image, cv2.COLOR_BGR2YCrCb)
    ycrcb[:, :, 0] = fn(np.ascontiguousarray(ycrcb[:, :, 0]))
    return cv2.cvtColor(ycrcb, cv2.COLOR_YCrCb2BGR)


def to_grey(image: np.ndarray) -> np.ndarray:
    """Luminance of ``image`` as ``(H, W) uint8`` (Y of YCrCb for BGR, the image if grey)."""
    image = check_image(image)
    if image.ndim == 2:
        return image
    return cv2.cvtColor(image, cv2.COLOR_BGR2YCrCb)[:, :, 0].copy()
