"""Statistics of a grey-level histogram: PDF, entropy, mean, contrast λ; FAST corner count."""

from dataclasses import asdict, dataclass

import cv2
import numpy as np

from aeroinspect.enhance._image import LEVELS, histogram, to_grey


def pdf(hist: np.ndarray) -> np.ndarray:
    """PDF(l) = n_l / N over the 256 levels (Eq. 3.3); ``(256,) float64``."""
    return hist / hist.sum()


def entropy(hist: np.ndarray) -> float:
    """Information content H = −Σ PDF(l)·ln PDF(l) (Eq. 3.10), in nats (natural log).

    The base matters: the temporal-reuse gate of 0.05 is applied in these units.
    """
    counts = hist[hist > 0]
    total = counts.sum()
    return float(np.log(total) - (counts * np.log(counts)).sum() / total)


def mean_level(hist: np.ndarray) -> float:
    """Mean grey level m_I of the histogram's image."""
    return float((hist * LEVELS).sum() / hist.sum())


def contrast(hist: np.ndarray) -> float:
    """λ: standard deviation of intensity normalised to [0, 1], i.e. std / 255 (Eq. 5.1)."""
    p = pdf(hist)
    mean = (p * LEVELS).sum()
    return float(np.sqrt(max((p * (LEVELS - mean) ** 2).sum(), 0.0)) / 255.0)


def fast_corner_count(grey: np.ndarray, threshold: int = 20) -> int:
    """Number of FAST-9 corners (non-maximum suppressed) at ``threshold``."""
    detector = cv2.FastFeatureDetector_create(threshold=threshold, nonmaxSuppression=True)
    return len(detector.detect(grey))


@dataclass(frozen=True)
class ImageStats:
    """What ``aeroinspect enhance --stats`` reports for one image."""

    mean: float
    contrast: float
    entropy: float
    fast_corners: int

    def as_dict(self) -> dict[str, float | int]:
        return asdict(self)


def image_stats(image: np.ndarray, fast_threshold: int = 20) -> ImageStats:
    """Mean, contrast λ, entropy (nats) and FAST corner count of an image's luminance."""
    grey = to_grey(image)
    hist = histogram(grey)
    return ImageStats(
        mean=mean_level(hist),
        contrast=contrast(hist),
        entropy=entropy(hist),
        fast_corners=fast_corner_count(grey, fast_threshold),
    )
