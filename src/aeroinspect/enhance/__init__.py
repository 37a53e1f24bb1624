"""Low-light image enhancement (SPEC §1): AGCWD, IAGCWD, AFE and the HE/CLAHE baselines.

Every method is a pure function ``fn(image, config) -> image`` over ``(H, W)`` grey or
``(H, W, 3)`` BGR uint8 images; colour images are enhanced on the Y channel of YCrCb and
keep their chroma. :class:`VideoEnhancer` adds the temporal curve reuse for video.
"""

from aeroinspect.enhance._image import check_image, histogram, on_luminance, to_grey
from aeroinspect.enhance.afe import AFEConfig, afe
from aeroinspect.enhance.baselines import CLAHEConfig, NoConfig, clahe, he, identity
from aeroinspect.enhance.gamma import (
    AGCWDConfig,
    IAGCWDConfig,
    agcwd,
    agcwd_lut,
    iagcwd,
    iagcwd_lut,
    weighted_gamma,
)
from aeroinspect.enhance.registry import METHODS, Method, enhance, get_method
from aeroinspect.enhance.stats import ImageStats, contrast, entropy, image_stats
from aeroinspect.enhance.video import CURVE_METHODS, VideoEnhancer

__all__ = [
    "CURVE_METHODS",
    "METHODS",
    "AFEConfig",
    "AGCWDConfig",
    "CLAHEConfig",
    "IAGCWDConfig",
    "ImageStats",
    "Method",
    "NoConfig",
    "VideoEnhancer",
    "afe",
    "agcwd",
    "agcwd_lut",
    "check_image",
    "clahe",
    "contrast",
    "enhance",
    "entropy",
    "get_method",
    "he",
    "histogram",
    "iagcwd",
    "iagcwd_lut",
    "identity",
    "image_stats",
    "on_luminance",
    "to_grey",
    "weighted_gamma",
]
