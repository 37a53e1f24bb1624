"""AFE enhancement: truncated adaptive gamma (contrast) plus unsharp masking (sharpness).

Eq. 5.1–5.17. With λ = std/255 of the image::

    T_mask = I_ce − I              (I_ce: IAGCWD of I; contrast branch, low contrast only)
    g_mask = I − I * G_σ           (unsharp mask, Gaussian low-pass, always)
    out    = I + α_sha·g_mask + β_con·T_mask    if λ ≤ 0.25
             I + α_sha·g_mask                   otherwise

computed in floating point and clipped to [0, 255]. Because I_ce is a table lookup of I,
the terms in I fold into one 256-entry float table g(I) = (1 + α_sha − β_con)·I + β_con·I_ce,
so the whole method is one histogram, one 5×5 blur, one lookup and one saturating
weighted sum: out = sat(g(I) − α_sha·(I * G_σ)). The blur is OpenCV's 8-bit Gaussian.
"""

from dataclasses import dataclass

import cv2
import numpy as np

from aeroinspect.enhance._image import LEVELS, histogram, on_luminance
from aeroinspect.enhance.gamma import IAGCWDConfig, iagcwd_lut
from aeroinspect.enhance.stats import contrast
from aeroinspect.errors import ConfigError


@dataclass(frozen=True)
class AFEConfig:
    """AFE parameters (defaults from the thesis; ``sigma``/``ksize`` are ours: not given there).

    alpha: weighting exponent α of the IAGCWD; tau: CDF truncation τ; alpha_sha: sharpening
    weight; beta_con: contrast-mask weight; sigma, ksize: the Gaussian low-pass;
    contrast_split: λ at or below which the contrast branch is added.
    """

    alpha: float = 0.5
    tau: float = 0.3
    alpha_sha: float = 1.0
    beta_con: float = 0.3
    sigma: float = 1.0
    ksize: int = 5
    contrast_split: float = 0.25

    def __post_init__(self) -> None:
        if self.ksize < 1 or self.ksize % 2 == 0:
            raise ConfigError(f"ksize must be a positive odd integer, got {self.ksize}")
        if self.sigma <= 0:
            raise ConfigError(f"sigma must be positive, got {self.sigma}")

    @property
    def iagcwd(self) -> IAGCWDConfig:
        return IAGCWDConfig(alpha=self.alpha, tau=self.tau)


def is_low_contrast(hist: np.ndarray, config: AFEConfig) -> bool:
    """Eq. 5.1: λ ≤ contrast_split."""
    return contrast(hist) <= config.contrast_split


def fused_table(ice_lut: np.ndarray | None, config: AFEConfig) -> np.ndarray:
    """g(l) of the module docstring as ``(256,) float32``; ``ice_lut=None``: no contrast term."""
    table = (1.0 + config.alpha_sha) * LEVELS
    if ice_lut is not None:
        table += config.beta_con * (ice_lut.astype(np.float64) - LEVELS)
    return table.astype(np.float32)


def apply_fused(grey: np.ndarray, table: np.ndarray, config: AFEConfig) -> np.ndarray:
    """sat(g(I) − α_sha · (I * G_σ)) as ``(H, W) uint8``."""
    blurred = cv2.GaussianBlur(grey, (config.ksize, config.ksize), config.sigma)
    return cv2.addWeighted(
        cv2.LUT(grey, table), 1.0, blurred, -config.alpha_sha, 0.0, dtype=cv2.CV_8U
    )


def afe_grey(grey: np.ndarray, config: AFEConfig) -> np.ndarray:
    """AFE on an ``(H, W) uint8`` luminance image."""
    hist = histogram(grey)
    ice = iagcwd_lut(hist, config.iagcwd) if is_low_contrast(hist, config) else None
    return apply_fused(grey, fused_table(ice, config), config)


def afe(image: np.ndarray, config: AFEConfig = AFEConfig()) -> np.ndarray:
    """AFE of an ``(H, W)`` or ``(H, W, 3)`` uint8 image (BGR: Y of YCrCb); same shape."""
    return on_luminance(image, lambda grey: afe_grey(grey, config))
