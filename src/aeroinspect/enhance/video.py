"""Frame-to-frame enhancement that reuses the gamma curve while the entropy holds (Eq. 3.10–3.11).

For every frame the entropy H (nats) of its grey-level histogram is compared with that of
the frame the stored curve came from; while |H − H_stored| ≤ ``entropy_gate`` (0.05) the
stored curve γ(l) is reused, otherwise it is recomputed from the current frame, whose
entropy is stored.

What reuse can save is the full-resolution histogram, not the curve: the 256-entry curve
costs ~20 µs, the histogram of a 752×480 frame ~200 µs. So the gate reads a histogram of
every ``gate_row_step``-th row only (default 8: 60 of 480 rows, an entropy estimate within
a few 1e-3 nats, with the same bias for both frames compared), and only a recompute pays
for the full histogram; a recompute frame's output therefore equals the per-frame method's.
With ``gate_row_step=1`` the gate costs as much as the method itself and reuse saves
nothing measurable (benchmarks/enhance.py).

``compensate=True`` (ours, not the thesis') re-indexes the stored γ by the ratio of mean
brightness, γ_now(l) = γ_stored(l · m_stored / m_now): AGCWD of a uniformly darker frame is
close to the stored curve read at rescaled levels, so a slow exposure drift no longer
leaves the output several grey levels off between recomputes. ``compensate=False`` is the
thesis-literal reuse.
"""

from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from aeroinspect.enhance._image import LEVELS, histogram, on_luminance
from aeroinspect.enhance.afe import AFEConfig, apply_fused, fused_table
from aeroinspect.enhance.gamma import (
    AGCWDConfig,
    IAGCWDConfig,
    gamma_lut,
    is_bright,
    negate_lut,
    weighted_gamma,
)
from aeroinspect.enhance.stats import contrast, entropy, mean_level
from aeroinspect.errors import ConfigError

CURVE_METHODS = ("agcwd", "iagcwd", "afe")


@dataclass(frozen=True)
class _Curve:
    gamma: np.ndarray | None
    entropy: float
    mean: float
    bright: bool


class VideoEnhancer:
    """Stateful enhancer for a video stream using ``agcwd``, ``iagcwd`` or ``afe``.

    Call it on each ``(H, W)`` or ``(H, W, 3)`` uint8 frame in order. ``frames`` and
    ``recomputes`` count the frames seen and how many of them recomputed the curve.
    """

    def __init__(
        self,
        method: str = "agcwd",
        config: Any = None,
        entropy_gate: float = 0.05,
        gate_row_step: int = 8,
        compensate: bool = True,
    ) -> None:
        defaults = {"agcwd": AGCWDConfig, "iagcwd": IAGCWDConfig, "afe": AFEConfig}
        if method not in defaults:
            raise ConfigError(
                f"VideoEnhancer reuses gamma curves, so it supports {', '.join(CURVE_METHODS)}; "
                f"apply {method!r} frame by frame instead"
            )
        if entropy_gate < 0 or gate_row_step < 1:
            raise ConfigError("entropy_gate must be >= 0 and gate_row_step >= 1")
        self.method = method
        self.config = defaults[method]() if config is None else config
        self.entropy_gate = entropy_gate
        self.gate_row_step = gate_row_step
        self.compensate = compensate
        self.frames = 0
        self.recomputes = 0
        self._curve: _Curve | None = None

    @property
    def recompute_rate(self) -> float:
        """Fraction of frames that recomputed the curve."""
        return self.recomputes / self.frames if self.frames else 0.0

    def reset(self) -> None:
        """Forget the stored curve and the counters."""
        self.frames = self.recomputes = 0
        self._curve = None

    def __call__(self, image: np.ndarray) -> np.ndarray:
        self.frames += 1
        return on_luminance(image, self._enhance_grey)

    def _enhance_grey(self, grey: np.ndarray) -> np.ndarray:
        gate_hist = histogram(grey, self.gate_row_step)
        if self.method == "afe":
            if contrast(gate_hist) > self.config.contrast_split:
                return apply_fused(grey, fused_table(None, self.config), self.config)
            return apply_fused(
                grey, fused_table(self._lut(grey, gate_hist), self.config), self.config
            )
        return cv2.LUT(grey, self._lut(grey, gate_hist))

    def _lut(self, grey: np.ndarray, gate_hist: np.ndarray) -> np.ndarray:
        h_now, mean = entropy(gate_hist), mean_level(gate_hist)
        bright = self.method != "agcwd" and is_bright(mean)
        work_mean = 255.0 - mean if bright else mean
        curve = self._curve
        if (
            curve is None
            or abs(h_now - curve.entropy) > self.entropy_gate
            or bright != curve.bright
            or (self.compensate and (work_mean <= 0.0 or curve.mean <= 0.0))
        ):
            full = histogram(grey)
            gamma = weighted_gamma(full[::-1] if bright else full, self.config.alpha)
            curve = self._curve = _Curve(gamma, h_now, work_mean, bright)
            self.recomputes += 1
            gamma_now = gamma
        elif curve.gamma is not None and self.compensate:
            gamma_now = np.interp(LEVELS * (curve.mean / work_mean), LEVELS, curve.gamma)
        else:
            gamma_now = curve.gamma
        lut = gamma_lut(gamma_now, getattr(self.config, "tau", 0.0))
        return negate_lut(lut) if bright else lut
