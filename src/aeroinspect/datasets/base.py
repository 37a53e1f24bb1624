"""The shared types of every reader: :class:`Frame` and :class:`Sequence`."""

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aeroinspect.camera import CameraRig
from aeroinspect.errors import InputError, read_text
from aeroinspect.trajectory import Trajectory


def read_image_list(
    path: Path, images: Path, delimiter: str | None, stamp: Callable[[str], float]
) -> tuple[list[float], list[Path]]:
    """``timestamp, filename`` lines (``#`` comments; e.g. TUM's ``rgb.txt``, EuRoC's
    ``data.csv``) with every image checked to exist under ``images``."""
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    stamps, files = [], []
    for number, line in enumerate(read_text(path).splitlines(), start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        parts = [p.strip() for p in text.split(delimiter)]
        if len(parts) != 2:
            raise InputError(f"{path}:{number}: {len(parts)} columns, expected 2 (timestamp file)")
        try:
            stamps.append(stamp(parts[0]))
        except ValueError:
            raise InputError(f"{path}:{number}: not a timestamp: {parts[0]!r}") from None
        image = images / parts[1]
        if not image.is_file():
            raise InputError(f"{path}:{number}: image {parts[1]} not found")
        files.append(image)
    return stamps, files


@dataclass(frozen=True)
class Frame:
    """One time step: ``image`` (the left one of a stereo pair) as stored, grey ``(H, W)``
    or BGR ``(H, W, 3)`` uint8; ``right`` for stereo; ``down``: where an IMU says gravity
    points, a unit vector in the (left, rectified) camera's frame, when one is known."""

    index: int
    timestamp: float
    image: np.ndarray
    right: np.ndarray | None = None
    down: np.ndarray | None = None


class Sequence:
    """A dataset: frames in time order, their camera, and ground truth where known.

    Subclasses set ``kind``, ``path``, ``rig``, ``timestamps`` and implement
    :meth:`_load`; ``assumed_rate`` is set when timestamps were made up from a rate.
    """

    kind = "sequence"

    def __init__(
        self,
        path: Path,
        rig: CameraRig,
        timestamps: np.ndarray,
        groundtruth: Trajectory | None = None,
        assumed_rate: float | None = None,
        notes: tuple[str, ...] = (),
    ) -> None:
        if len(timestamps) == 0:
            raise InputError(f"{path}: no frames")
        steps = np.diff(timestamps)
        if (steps <= 0).any():
            i = int(np.flatnonzero(steps <= 0)[0]) + 1
            raise InputError(
                f"{path}: frame {i} timestamp {timestamps[i]!r} is not after "
                f"{timestamps[i - 1]!r} (duplicate or unsorted)"
            )
        self.path, self.rig, self.timestamps = path, rig, np.asarray(timestamps, np.float64)
        self.groundtruth, self.assumed_rate, self.notes = groundtruth, assumed_rate, notes

    def __len__(self) -> int:
        return len(self.timestamps)

    def frame(self, index: int) -> Frame:
        if not 0 <= index < len(self):
            raise IndexError(index)
        return self._load(index)

    def _load(self, index: int) -> Frame:
        raise NotImplementedError

    def __iter__(self) -> Iterator[Frame]:
        for i in range(len(self)):
            yield self._load(i)

    def info(self) -> dict[str, object]:
        """What ``aeroinspect datasets info`` prints."""
        first = self.frame(0)
        t = self.timestamps
        cam = self.rig.left
        out: dict[str, object] = {
            "format": self.kind,
            "path": str(self.path),
            "frames": len(self),
            "stereo": self.rig.stereo,
            "rate_hz": float(1.0 / np.median(np.diff(t))) if len(t) > 1 else None,
            "duration_s": float(t[-1] - t[0]),
            "timestamps": f"assumed from {self.assumed_rate:g} Hz"
            if self.assumed_rate
            else "from the dataset",
            "resolution": [int(first.image.shape[1]), int(first.image.shape[0])],
            "channels": 1 if first.image.ndim == 2 else int(first.image.shape[2]),
            "camera": {
                "fx": cam.fx,
                "fy": cam.fy,
                "cx": cam.cx,
                "cy": cam.cy,
                "distortion": list(cam.distortion),
            },
            "groundtruth": self._gt_coverage(),
            "notes": list(self.notes),
        }
        if self.rig.stereo:
            out["baseline_m"] = self.rig.rectifier().baseline
        return out

    def _gt_coverage(self, max_diff: float = 0.02) -> dict[str, object] | None:
        if self.groundtruth is None:
            return None
        gt = self.groundtruth.timestamps
        j = np.clip(np.searchsorted(gt, self.timestamps), 1, len(gt) - 1) if len(gt) > 1 else 0
        nearest = (
            np.minimum(np.abs(gt[j] - self.timestamps), np.abs(gt[j - 1] - self.timestamps))
            if len(gt) > 1
            else np.abs(gt[0] - self.timestamps)
        )
        return {
            "poses": len(gt),
            "frames_covered": int((nearest <= max_diff).sum()),
            "within_s": max_diff,
            "repeated_stamps": int((np.diff(gt) == 0).sum()),
        }
