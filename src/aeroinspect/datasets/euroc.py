"""EuRoC MAV (ASL folder layout): camera calibration and stereo image pairs."""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aeroinspect.camera import PinholeCamera, StereoRectifier
from aeroinspect.config import load_yaml
from aeroinspect.datasets.media import read_image
from aeroinspect.errors import InputError


def read_sensor(path: Path) -> tuple[PinholeCamera, np.ndarray]:
    """A camera's ``sensor.yaml``: its intrinsics and ``T_BS`` (camera to body, 4×4)."""
    data = load_yaml(path)
    try:
        fx, fy, cx, cy = (float(v) for v in data["intrinsics"])
        width, height = (int(v) for v in data["resolution"])
        distortion = tuple(float(v) for v in data["distortion_coefficients"])
        T_BS = np.asarray(data["T_BS"]["data"], dtype=np.float64).reshape(4, 4)
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(f"{path}: not an EuRoC sensor.yaml ({exc})") from None
    if data.get("camera_model", "pinhole") != "pinhole":
        raise InputError(f"{path}: camera model {data['camera_model']!r} is not pinhole")
    return PinholeCamera(fx, fy, cx, cy, (width, height), distortion), T_BS


def _frames(cam: Path) -> dict[int, Path]:
    frames = {int(p.stem): p for p in (cam / "data").glob("*.png")}
    if not frames:
        raise InputError(f"{cam / 'data'}: no PNG frames")
    return frames


@dataclass(frozen=True)
class EurocStereo:
    """The cam0/cam1 pair of an EuRoC ``mav0`` folder, rectified."""

    root: Path
    rectifier: StereoRectifier
    stamps: tuple[int, ...]

    @classmethod
    def open(cls, path: Path) -> "EurocStereo":
        root = path / "mav0" if (path / "mav0").is_dir() else path
        if not (root / "cam0").is_dir() or not (root / "cam1").is_dir():
            raise InputError(f"{path}: no cam0 and cam1 folders (expected EuRoC's mav0 layout)")
        left, T_B0 = read_sensor(root / "cam0" / "sensor.yaml")
        right, T_B1 = read_sensor(root / "cam1" / "sensor.yaml")
        f0, f1 = _frames(root / "cam0"), _frames(root / "cam1")
        if set(f0) != set(f1):
            raise InputError(f"{root}: cam0 and cam1 timestamps differ ({len(f0)} vs {len(f1)})")
        T_right_left = np.linalg.inv(T_B1) @ T_B0
        return cls(root, StereoRectifier(left, right, T_right_left), tuple(sorted(f0)))

    def __len__(self) -> int:
        return len(self.stamps)

    def pair(self, index: int, rectified: bool = True) -> tuple[np.ndarray, np.ndarray]:
        """Grey (left, right) images of frame ``index``."""
        stamp = self.stamps[index]
        left = read_image(self.root / "cam0" / "data" / f"{stamp}.png")
        right = read_image(self.root / "cam1" / "data" / f"{stamp}.png")
        if left.ndim != 2 or right.ndim != 2:
            raise InputError(f"{self.root}: frame {stamp} is not grey")
        return self.rectifier.rectify(left, right) if rectified else (left, right)
