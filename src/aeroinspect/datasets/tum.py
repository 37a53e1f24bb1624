"""TUM RGB-D: ``rgb.txt`` (timestamp filename), ``groundtruth.txt``, intrinsics from a file."""

from pathlib import Path

import numpy as np

from aeroinspect.camera import CameraRig
from aeroinspect.datasets.base import Frame, Sequence, read_image_list
from aeroinspect.datasets.media import read_image
from aeroinspect.trajectory import Trajectory, read_tum


def read_index(path: Path) -> tuple[np.ndarray, list[Path]]:
    """``timestamp filename`` lines (``#`` comments) of a TUM ``rgb.txt``."""
    stamps, files = read_image_list(path, path.parent, None, float)
    return np.array(stamps), files


class TumSequence(Sequence):
    kind = "tum"

    def __init__(self, path: Path, rig: CameraRig, gt: Path | None = None) -> None:
        stamps, self.files = read_index(path / "rgb.txt")
        gt_path = gt if gt is not None else path / "groundtruth.txt"
        groundtruth: Trajectory | None = None
        if gt is not None or gt_path.is_file():
            groundtruth = read_tum(gt_path, allow_duplicates=True)
        super().__init__(path, rig, stamps, groundtruth)

    def _load(self, index: int) -> Frame:
        return Frame(index, float(self.timestamps[index]), read_image(self.files[index]))
