"""FAST thresholds: ORB-SLAM3's fixed pair, or the thesis' contrast-adaptive pair (§5.3.2).

Adaptive (Eq. 5.18–5.19), with λ the normalised contrast std/255 of the frame::

    θ_ini = round(ω·λ + 20),   θ_min = max(1, round(ω·λ / 2)),   ω = 128

and, our addition, a noise floor: θ_ini ≥ 4k·σ̂ and θ_min ≥ k·σ̂ (rounded), σ̂ the
sensor-noise estimate of the image FAST runs on (:func:`noise_sigma`). The thesis lowers θ
on dark, low-contrast frames; on a real dark frame the enhancement has multiplied the
sensor noise (σ 2 grey levels becomes σ̂ ≈ 9.5 after AFE at intensity × 0.05), and
θ_ini ≈ 21 then lets noise corners crowd out the real ones. With the floor the first
pass keeps corners that stand clear of the noise, and the second still takes anything
above it in the cells left empty. On well-lit frames the floor lies below both formulas
and changes nothing; ``k = 0`` gives the thesis' formulas exactly.
"""

import cv2
import numpy as np

from aeroinspect.errors import ConfigError

POLICIES = ("fixed", "adaptive")

_LAPLACE_DIFF = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)


def noise_sigma(grey: np.ndarray) -> float:
    """Immerkær's fast estimate of the standard deviation of additive white noise in an
    ``(H, W)`` uint8 image (grey levels): the mean absolute response to the difference of
    two Laplacians, × √(π/2) / 6, over the interior. Images under 3×3 give 0."""
    h, w = grey.shape
    if h < 3 or w < 3:
        return 0.0
    response = cv2.filter2D(grey, cv2.CV_16S, _LAPLACE_DIFF)[1:-1, 1:-1]
    total = cv2.norm(response, cv2.NORM_L1)
    return float(total * np.sqrt(np.pi / 2) / (6.0 * (h - 2) * (w - 2)))


def fast_thresholds(
    policy: str,
    contrast: float,
    fixed: tuple[int, int] = (20, 7),
    omega: float = 128.0,
    noise: float = 0.0,
    noise_factor: float = 0.0,
) -> tuple[int, int]:
    """``(θ_ini, θ_min)`` for ``policy`` ``"fixed"`` or ``"adaptive"`` at contrast λ ∈ [0, 1].
    The adaptive pair is raised to at least (4k·σ̂, k·σ̂), k = ``noise_factor`` and
    σ̂ = ``noise`` (grey levels)."""
    if policy == "fixed":
        return fixed
    if policy != "adaptive":
        raise ConfigError(f"unknown threshold policy {policy!r}; choose one of {POLICIES}")
    if not 0.0 <= contrast <= 1.0:
        raise ConfigError(f"contrast λ must lie in [0, 1], got {contrast}")
    if noise < 0.0 or noise_factor < 0.0:
        raise ConfigError(f"noise and noise_factor must be >= 0, got {noise}, {noise_factor}")
    floor = noise_factor * noise
    ini = round(omega * contrast + 20.0)
    low = max(1, round(omega * contrast / 2.0))
    return max(ini, round(4.0 * floor)), max(low, round(floor))
