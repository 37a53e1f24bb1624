"""Open any supported dataset by looking at what a path holds."""

from pathlib import Path

from aeroinspect.camera import CameraRig, PinholeCamera, rig_from_mapping
from aeroinspect.config import load_yaml
from aeroinspect.datasets.base import Sequence
from aeroinspect.datasets.euroc import EurocSequence
from aeroinspect.datasets.folder import FolderSequence, VideoSequence
from aeroinspect.datasets.kitti import KittiSequence
from aeroinspect.datasets.media import folder_images, is_video_path, open_video, read_image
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
    intrinsics: str | None = None,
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
        capture, video = open_video(path)
        capture.release()
        if camera is None and intrinsics is None:
            raise InputError(f"{path}: a video needs --camera CAM.yaml or --intrinsics")
        size = (video.width, video.height)
        rig = rig_from_intrinsics(intrinsics, size) if intrinsics else load_rig(camera, size)
        return VideoSequence(path, rig)
    first = read_index(path / "rgb.txt")[1][0] if fmt == "tum" else folder_images(path)[0]
    h, w = read_image(first).shape[:2]
    found = None if intrinsics else camera or _find_camera(path)
    if intrinsics:
        rig = rig_from_intrinsics(intrinsics, (w, h))
    elif found is not None:
        rig = load_rig(found, (w, h))
    else:
        raise InputError(f"{path}: no camera file; give --camera CAM.yaml or --intrinsics")
    if fmt == "tum":
        seq: Sequence = TumSequence(path, rig, gt)
    else:
        seq = FolderSequence(path, rig, fps or 20.0)
    if found is not None and camera is None:
        seq.notes = (*seq.notes, f"camera from {found}")
    return seq


def rig_from_intrinsics(text: str, size: tuple[int, int]) -> CameraRig:
    """``fx,fy,cx,cy[,k1,k2,p1,p2[,k3]]`` from the command line."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise InputError(f"--intrinsics {text!r}: expected comma-separated numbers") from None
    if len(values) not in (4, 8, 9):
        raise InputError(f"--intrinsics {text!r}: give fx,fy,cx,cy[,k1,k2,p1,p2[,k3]]")
    dist = tuple(values[4:]) if len(values) > 4 else (0.0, 0.0, 0.0, 0.0)
    return CameraRig(PinholeCamera(*values[:4], size, dist))
