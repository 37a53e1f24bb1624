"""KITTI odometry: ``calib.txt`` (``P0:`` keys or bare rows), ``image_0``/``image_1`` or
``image_l``/``image_r``, ``times.txt`` (else an assumed rate), ``poses.txt``."""

from pathlib import Path

import numpy as np

from aeroinspect.camera import CameraRig, PinholeCamera
from aeroinspect.datasets.base import Frame, Sequence
from aeroinspect.datasets.media import IMAGE_SUFFIXES, read_image
from aeroinspect.errors import InputError, read_text
from aeroinspect.trajectory import read_kitti

FOLDERS = (("image_0", "image_1"), ("image_l", "image_r"))


def read_calib(path: Path) -> dict[str, np.ndarray]:
    """Projection matrices ``P0``, ``P1``, … (3×4) of a KITTI ``calib.txt``."""
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    out: dict[str, np.ndarray] = {}
    for number, line in enumerate(read_text(path).splitlines(), start=1):
        text = line.strip()
        if not text:
            continue
        key, sep, rest = text.partition(":")
        name, values = (key.strip(), rest.split()) if sep else (f"P{len(out)}", text.split())
        if not name.startswith("P"):
            continue  # Tr:, Tr_velo_to_cam: and the like
        try:
            matrix = np.array([float(v) for v in values]).reshape(3, 4)
        except ValueError:
            raise InputError(f"{path}:{number}: expected 12 numbers for {name}") from None
        out[name] = matrix
    if "P0" not in out:
        raise InputError(f"{path}: no projection matrix P0")
    return out


def _images(folder: Path) -> list[Path]:
    files = sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    if not files:
        raise InputError(f"{folder}: no images")
    return files


class KittiSequence(Sequence):
    kind = "kitti"

    def __init__(self, path: Path, fps: float = 10.0, gt: Path | None = None) -> None:
        calib = read_calib(path / "calib.txt")
        left_dir = right_dir = None
        for left_name, right_name in FOLDERS:
            if (path / left_name).is_dir():
                left_dir = path / left_name
                right_dir = path / right_name if (path / right_name).is_dir() else None
                break
        if left_dir is None:
            raise InputError(f"{path}: no image_0/ or image_l/ folder")
        self.left = _images(left_dir)
        self.right = _images(right_dir) if right_dir is not None else None
        if self.right is not None and len(self.right) != len(self.left):
            raise InputError(f"{path}: {len(self.left)} left but {len(self.right)} right images")
        size = read_image(self.left[0]).shape[1::-1]
        P0 = calib["P0"]
        cam = PinholeCamera(P0[0, 0], P0[1, 1], P0[0, 2], P0[1, 2], (int(size[0]), int(size[1])))
        rig = CameraRig(cam, None)
        if self.right is not None and "P1" in calib:
            T = np.eye(4)
            T[0, 3] = calib["P1"][0, 3] / calib["P1"][0, 0]  # = −baseline (images rectified)
            rig = CameraRig(cam, None, cam, T)
        assumed = None
        times = path / "times.txt"
        if times.is_file():
            stamps = np.array([float(v) for v in read_text(times).split()])
            if len(stamps) != len(self.left):
                raise InputError(f"{times}: {len(stamps)} timestamps for {len(self.left)} images")
        else:
            stamps, assumed = np.arange(len(self.left)) / fps, fps
        gt_path = gt if gt is not None else path / "poses.txt"
        groundtruth = None
        if gt is not None or gt_path.is_file():
            groundtruth = read_kitti(gt_path, times if times.is_file() else None, fps)
            if len(groundtruth) != len(self.left):
                raise InputError(f"{gt_path}: {len(groundtruth)} poses for {len(self.left)} images")
        super().__init__(path, rig, stamps, groundtruth, assumed)

    def _load(self, index: int) -> Frame:
        right = read_image(self.right[index]) if self.right is not None else None
        return Frame(index, float(self.timestamps[index]), read_image(self.left[index]), right)
