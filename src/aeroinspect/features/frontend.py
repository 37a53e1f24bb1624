"""Front ends: an enhancer and an ORB threshold policy, selected by name (SPEC §3).

``th`` and ``afe`` take λ from the raw frame (the enhancement step computes it anyway;
§5.3.2); the others use ORB-SLAM3's fixed thresholds.
"""

from dataclasses import dataclass, replace

import numpy as np

from aeroinspect.enhance import contrast, enhance, histogram, to_grey
from aeroinspect.errors import ConfigError
from aeroinspect.features.orb import Features, ORBConfig, ORBExtractor


@dataclass(frozen=True)
class FrontEnd:
    """``enhancer``: an enhancement method name (``identity`` for none); ``threshold``:
    ``fixed`` or ``adaptive``."""

    name: str
    enhancer: str
    threshold: str


FRONTENDS: dict[str, FrontEnd] = {
    f.name: f
    for f in (
        FrontEnd("orb", "identity", "fixed"),
        FrontEnd("he", "he", "fixed"),
        FrontEnd("clahe", "clahe", "fixed"),
        FrontEnd("agcwd", "agcwd", "fixed"),
        FrontEnd("iagc", "iagcwd", "fixed"),
        FrontEnd("ie", "afe", "fixed"),
        FrontEnd("th", "identity", "adaptive"),
        FrontEnd("afe", "afe", "adaptive"),
    )
}


def get_frontend(name: str) -> FrontEnd:
    try:
        return FRONTENDS[name]
    except KeyError:
        raise ConfigError(
            f"unknown front end {name!r}; choose one of: {', '.join(FRONTENDS)}"
        ) from None


class FrontEndRunner:
    """Enhance a frame and extract ORB features from it, as one named front end does."""

    def __init__(self, frontend: FrontEnd, config: ORBConfig = ORBConfig()) -> None:
        self.frontend = frontend
        self.extractor = ORBExtractor(replace(config, threshold=frontend.threshold))

    def __call__(self, image: np.ndarray) -> tuple[np.ndarray, Features]:
        """The enhanced grey frame and its features."""
        grey = to_grey(image)
        lam = contrast(histogram(grey))
        enhanced = enhance(grey, self.frontend.enhancer)
        return enhanced, self.extractor.extract(enhanced, contrast_value=lam)
