"""Trajectory plots: top and side views of reference and estimate, and the error over time."""

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from evo.core.trajectory import PoseTrajectory3D


def error_figure(
    reference: PoseTrajectory3D,
    estimate: PoseTrajectory3D,
    error: np.ndarray,
    path: Path,
    title: str,
) -> None:
    """Three panels: x–y (top view), x–z (side view), and the error against time."""
    ref, est = reference.positions_xyz, estimate.positions_xyz
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    for ax, (i, j), name in zip(
        axes[:2], ((0, 1), (0, 2)), ("top (x–y)", "side (x–z)"), strict=True
    ):
        ax.plot(ref[:, i], ref[:, j], "k--", lw=1, label="reference")
        ax.plot(est[:, i], est[:, j], "C0", lw=1.2, label="estimate")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(name)
        ax.set_xlabel("xyz"[i] + " [m]")
        ax.set_ylabel("xyz"[j] + " [m]")
    axes[0].legend(loc="best", fontsize=8)
    t = estimate.timestamps - estimate.timestamps[0]
    axes[2].plot(t, error, "C3", lw=1)
    axes[2].axhline(float(np.sqrt(np.mean(error**2))), color="k", lw=0.8, ls=":", label="rmse")
    axes[2].set_xlabel("time [s]")
    axes[2].set_ylabel("error")
    axes[2].set_title("error over time")
    axes[2].legend(loc="best", fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
