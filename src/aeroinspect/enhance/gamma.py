"""Adaptive gamma correction with weighting distribution: AGCWD and the truncated IAGCWD.

AGCWD (§3.2.1.1, Eq. 3.2–3.9)::

    PDF_wd(l) = PDF_max · ((PDF(l) − PDF_min) / (PDF_max − PDF_min))^α
    CDF_wd(l) = Σ_{k≤l} PDF_wd(k) / Σ_all PDF_wd        (the cumulative sum up to l)
    γ(l)      = 1 − CDF_wd(l)
    F(l)      = 255 · (l / 255)^γ(l)                     (applied as a 256-entry table)

IAGCWD (§5.3.1, Eq. 5.7–5.11) classifies by t = (m_I − 128) / 128: a dimmed image (t < 0)
uses the truncated γ' = max(τ, γ); a bright one (t ≥ 0) is enhanced as its negative
255 − I and inverted back. A constant image (one grey level, or PDF_max = PDF_min) has no
distribution to reshape and is returned unchanged.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from aeroinspect.enhance._image import LEVELS, histogram, on_luminance

IDENTITY_LUT = np.arange(256, dtype=np.uint8)


@dataclass(frozen=True)
class AGCWDConfig:
    """AGCWD parameters. ``alpha``: weighting exponent α of Eq. 3.6."""

    alpha: float = 0.5


@dataclass(frozen=True)
class IAGCWDConfig:
    """IAGCWD parameters. ``alpha``: weighting exponent α; ``tau``: truncation τ of Eq. 5.9."""

    alpha: float = 0.5
    tau: float = 0.3


def weighted_gamma(hist: np.ndarray, alpha: float) -> np.ndarray | None:
    """γ(l) = 1 − CDF_wd(l) for a ``(256,)`` histogram; ``None`` if it is degenerate.

    Degenerate: a single occupied level, or PDF_max = PDF_min (nothing to reweight).
    """
    p = hist / hist.sum()
    p_max, p_min = p.max(), p.min()
    if p_max == p_min or np.count_nonzero(hist) < 2:
        return None
    weighted = p_max * ((p - p_min) / (p_max - p_min)) ** alpha
    cdf = np.cumsum(weighted)
    return 1.0 - cdf / cdf[-1]


def gamma_lut(gamma: np.ndarray | None, tau: float = 0.0) -> np.ndarray:
    """The table F(l) = 255 · (l/255)^max(τ, γ(l)), rounded to ``(256,) uint8``.

    ``gamma=None`` (a degenerate histogram) gives the identity table.
    """
    if gamma is None:
        return IDENTITY_LUT.copy()
    curve = 255.0 * (LEVELS / 255.0) ** np.maximum(gamma, tau)
    return np.rint(curve).astype(np.uint8)


def negate_lut(lut: np.ndarray) -> np.ndarray:
    """Table of I ↦ 255 − lut[255 − I]: a table built on the negative image, mapped back."""
    return (255 - lut[::-1]).astype(np.uint8)


def is_bright(mean: float) -> bool:
    """Eq. 5.7–5.8: bright when t = (m_I − 128) / 128 ≥ 0."""
    return (mean - 128.0) / 128.0 >= 0.0


def agcwd_lut(hist: np.ndarray, config: AGCWDConfig = AGCWDConfig()) -> np.ndarray:
    """AGCWD table for a histogram."""
    return gamma_lut(weighted_gamma(hist, config.alpha))


def iagcwd_lut(hist: np.ndarray, config: IAGCWDConfig = IAGCWDConfig()) -> np.ndarray:
    """IAGCWD table for a histogram (truncated γ; negative image when bright)."""
    mean = float((hist * LEVELS).sum() / hist.sum())
    if is_bright(mean):
        negative = hist[::-1]
        return negate_lut(gamma_lut(weighted_gamma(negative, config.alpha), config.tau))
    return gamma_lut(weighted_gamma(hist, config.alpha), config.tau)


def agcwd(image: np.ndarray, config: AGCWDConfig = AGCWDConfig()) -> np.ndarray:
    """AGCWD of an ``(H, W)`` or ``(H, W, 3)`` uint8 image (BGR: Y of YCrCb); same shape."""
    return on_luminance(image, lambda grey: cv2.LUT(grey, agcwd_lut(histogram(grey), config)))


def iagcwd(image: np.ndarray, config: IAGCWDConfig = IAGCWDConfig()) -> np.ndarray:
    """IAGCWD of an ``(H, W)`` or ``(H, W, 3)`` uint8 image (BGR: Y of YCrCb); same shape."""
    return on_luminance(image, lambda grey: cv2.LUT(grey, iagcwd_lut(histogram(grey), config)))
