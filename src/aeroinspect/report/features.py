"""Drawings of keypoints and stereo matches."""

import cv2
import numpy as np

from aeroinspect.features import Features, StereoMatches


def _bgr(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_GRAY2BGR) if image.ndim == 2 else image.copy()


def draw_keypoints(image: np.ndarray, features: Features) -> np.ndarray:
    """Keypoints as circles of their scale with their orientation, coloured by octave."""
    canvas = _bgr(image)
    colours = cv2.applyColorMap(np.linspace(0, 255, 8).astype(np.uint8), cv2.COLORMAP_TURBO)
    for (x, y), octave, scale, angle in zip(
        features.xy, features.octave, features.scale, features.angle, strict=True
    ):
        colour = tuple(int(c) for c in colours[min(int(octave), 7), 0])
        radius = max(2, int(round(4 * scale)))
        centre = (int(round(x)), int(round(y)))
        cv2.circle(canvas, centre, radius, colour, 1, cv2.LINE_AA)
        tip = (
            int(round(x + radius * np.cos(np.radians(angle)))),
            int(round(y + radius * np.sin(np.radians(angle)))),
        )
        cv2.line(canvas, centre, tip, colour, 1, cv2.LINE_AA)
    return canvas


def draw_stereo(
    left: np.ndarray, right: np.ndarray, fl: Features, fr: Features, matches: StereoMatches
) -> np.ndarray:
    """The pair side by side, each match a line coloured by disparity (near = warm)."""
    canvas = np.hstack([_bgr(left), _bgr(right)])
    offset = left.shape[1]
    if len(matches):
        scale = max(float(matches.disparity.max()), 1.0)
        levels = np.clip(matches.disparity / scale * 255, 0, 255).astype(np.uint8)
        colours = cv2.applyColorMap(levels.reshape(-1, 1), cv2.COLORMAP_TURBO)[:, 0]
        for i, j, colour in zip(matches.left, matches.right, colours, strict=True):
            a = tuple(int(round(v)) for v in fl.xy[i])
            b = (int(round(fr.xy[j, 0])) + offset, int(round(fr.xy[j, 1])))
            cv2.line(canvas, a, b, tuple(int(c) for c in colour), 1, cv2.LINE_AA)
    return canvas
