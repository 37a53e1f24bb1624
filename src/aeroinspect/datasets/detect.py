"""Open any supported dataset by looking at what a path holds."""

from pathlib import Path

from aeroinspect.camera import CameraRig, rig_from_mapping
from aeroinspect.config import load_yaml
from aeroinspect.datasets.base import Sequence
from aeroinspect.datasets.euroc import EurocSequence
from aeroinspect.datasets.folder import FolderSequence, VideoSequence
from aeroinspect.datasets.kitti import KittiSequence
from aeroinspect.datasets.media import folder_images, is_video_path, read_image
from aeroinspect.datasets.rosbag import BagSequence, is_bag
from aeroinspect.datasets.tum import TumSequence, read_index
from aeroinspect.errors import InputError

FORMATS = ("euroc", "tum", "kitti", "folder", "video", "bag")


def detect_format(path: Path) -> str:
    """``euroc``, ``tum``, ``kitti``, ``bag``, ``folder`` or ``video`` from what ``path`` holds."""
    if not path.exists():
        raise InputError(f"{path}: no such file or folder")
    if is_bag(path):
        return "bag"
    if path.is_file():
        if is_video_path(path):
            return "video"
        raise InputError(f"{path}: not a dataset folder or a video")
    if (path / "mav0" / "cam0").is_dir() or (path / "cam0" / "data.csv").is_file():
        return "euroc"
    if (path / "rgb.txt").is_file():
        return "tum"
    if (path / "calib.txt").is_file() and any((path / d).is_dir() for d in ("image_0", "image_l")):
        return "kitti"
    return "folder"


def load_rig(camera: Path, size: tuple[int, int] | None = None) -> CameraRig:
    """A camera file: CAM.yaml, ORB-SLAM settings or EuRoC sensor.yaml."""
    return rig_from_mapping(load_yaml(camera), str(camera), size)


def _find_camera(path: Path) -> Path | None:
    for name in ("CAM.yaml", "camera.yaml"):
        if (path / name).is_file():
            return path / name
    calib = sorted((path / "calib").glob("*.yaml")) if (path / "calib").is_dir() else []
    return calib[0] if len(calib) == 1 else None


def open_dataset(
    path: Path,
    fmt: str | None = None,
    camera: Path | None = None,
    gt: Path | None = None,
    fps: float | None = None,
    mono: bool = False,
    topic: str | None = None,
) -> Sequence:
    """Open ``path`` as ``fmt`` (detected when None). ``camera`` is required for folders and
    videos, and for TUM unless the folder holds CAM.yaml or a single calib/*.yaml."""
    fmt = fmt or detect_format(path)
    if fmt not in FORMATS:
        raise InputError(f"unknown dataset format {fmt!r}; choose one of {', '.join(FORMATS)}")
    if fmt == "euroc":
        return EurocSequence(path, stereo=not mono, gt=gt)
    if fmt == "kitti":
        return KittiSequence(path, fps or 10.0, gt)
    if fmt == "bag":
        return BagSequence(path, topic, load_rig(camera) if camera else None)
    if fmt == "video":
        if camera is None:
            raise InputError(f"{path}: a video needs --camera CAM.yaml")
        return VideoSequence(path, load_rig(camera))
    found = camera or _find_camera(path)
    if found is None:
        raise InputError(f"{path}: no camera file; give --camera CAM.yaml")
    if fmt == "tum":
        _, files = read_index(path / "rgb.txt")
        size = read_image(files[0]).shape[1::-1]
        seq: Sequence = TumSequence(path, load_rig(found, (int(size[0]), int(size[1]))), gt)
    else:
        size = read_image(folder_images(path)[0]).shape[1::-1]
        seq = FolderSequence(path, load_rig(found, (int(size[0]), int(size[1]))), fps or 20.0)
    if camera is None:
        seq.notes = (*seq.notes, f"camera from {found}")
    return seq
