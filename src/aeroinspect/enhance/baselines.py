"""The thesis' comparison methods: identity, global histogram equalisation, CLAHE."""

from dataclasses import dataclass

import cv2
import numpy as np

from aeroinspect.enhance._image import check_image, on_luminance
from aeroinspect.errors import ConfigError


@dataclass(frozen=True)
class NoConfig:
    """Methods without parameters."""


@dataclass(frozen=True)
class CLAHEConfig:
    """CLAHE parameters: contrast ``clip_limit`` and ``tiles`` × ``tiles`` grid."""

    clip_limit: float = 2.0
    tiles: int = 8

    def __post_init__(self) -> None:
        if self.tiles < 1:
            raise ConfigError(f"tiles must be at least 1, got {self.tiles}")
        if self.clip_limit <= 0:
            raise ConfigError(f"clip_limit must be positive, got {self.clip_limit}")


def identity(image: np.ndarray, config: NoConfig = NoConfig()) -> np.ndarray:
    """A copy of the image, unchanged."""
    return check_image(image).copy()


def he(image: np.ndarray, config: NoConfig = NoConfig()) -> np.ndarray:
    """Global histogram equalisation (``cv2.equalizeHist``) of the luminance."""
    return on_luminance(image, cv2.equalizeHist)


def clahe(image: np.ndarray, config: CLAHEConfig = CLAHEConfig()) -> np.ndarray:
    """Contrast-limited adaptive histogram equalisation of the luminance."""
    op = cv2.createCLAHE(clipLimit=config.clip_limit, tileGridSize=(config.tiles, config.tiles))
    return on_luminance(image, op.apply)
