"""Calibration figures."""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np


def calibration_figure(
    corners: list[np.ndarray], errors: np.ndarray, size: tuple[int, int], path: Path, title: str
) -> None:
    """Where the board corners fell in the image (coverage) and the error of each view."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(12, 4.5), gridspec_kw={"width_ratios": [3, 2]})
    for i, c in enumerate(corners):
        a.plot(c[:, 0, 0], c[:, 0, 1], ".", ms=3, color=plt.cm.viridis(i / max(len(corners), 1)))
    a.set_xlim(0, size[0])
    a.set_ylim(size[1], 0)
    a.set_aspect("equal")
    a.set_title("board corners (coverage of the image)")
    b.bar(np.arange(len(errors)), errors, color="C0")
    b.set_xlabel("view")
    b.set_ylabel("RMS reprojection error [px]")
    b.set_title("error per view")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
