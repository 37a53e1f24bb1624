"""Before/after figures for the enhancement methods."""

from collections.abc import Mapping
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from aeroinspect.enhance import histogram, image_stats, to_grey


def comparison_figure(results: Mapping[str, np.ndarray], path: Path, title: str = "") -> None:
    """One PNG with each method's image side by side above its grey-level histogram.

    ``results`` maps a method name to its output (``identity`` first reads as "original").
    Each panel is titled with the mean, contrast λ and FAST (θ=20) corner count.
    """
    names = list(results)
    fig, axes = plt.subplots(
        2,
        len(names),
        figsize=(3.2 * len(names), 5.0),
        gridspec_kw={"height_ratios": [3, 1]},
        squeeze=False,
    )
    for col, name in enumerate(names):
        image = results[name]
        stats = image_stats(image)
        top, bottom = axes[0, col], axes[1, col]
        if image.ndim == 2:
            top.imshow(image, cmap="gray", vmin=0, vmax=255)
        else:
            top.imshow(image[:, :, ::-1])
        top.set_title(
            f"{name}\nmean {stats.mean:.0f}  λ {stats.contrast:.3f}  FAST {stats.fast_corners}",
            fontsize=9,
        )
        top.axis("off")
        bottom.fill_between(np.arange(256), histogram(to_grey(image)), step="mid", color="0.3")
        bottom.set_xlim(0, 255)
        bottom.set_yticks([])
        bottom.tick_params(labelsize=7)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
