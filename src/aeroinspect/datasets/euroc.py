"""EuRoC MAV (ASL folder layout): camera calibration and stereo image pairs."""

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from aeroinspect.camera import CameraRig, PinholeCamera, StereoRectifier
from aeroinspect.config import load_yaml
from aeroinspect.datasets.base import Frame, Sequence, read_image_list
from aeroinspect.datasets.media import read_image, write_image
from aeroinspect.errors import InputError
from aeroinspect.trajectory import Trajectory, read_trajectory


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


def read_cam_csv(cam: Path) -> tuple[np.ndarray, list[Path]]:
    """``data.csv`` of an EuRoC camera: ns timestamps and image files (checked to exist)."""
    stamps, files = read_image_list(cam / "data.csv", cam / "data", ",", int)
    return np.array(stamps, dtype=np.int64), files


class EurocSequence(Sequence):
    """EuRoC ASL ``mav0``: cam0 (mono) or cam0 + cam1 (stereo, unrectified as recorded;
    ``rig.rectifier()`` rectifies). Ground truth from ``state_groundtruth_estimate0``."""

    kind = "euroc"

    def __init__(self, path: Path, stereo: bool = True, gt: Path | None = None) -> None:
        root = path / "mav0" if (path / "mav0").is_dir() else path
        if not (root / "cam0").is_dir():
            raise InputError(f"{path}: no cam0 folder (expected EuRoC's mav0 layout)")
        left, T_B0 = read_sensor(root / "cam0" / "sensor.yaml")
        stamps, self.left = read_cam_csv(root / "cam0")
        self.right: list[Path] | None = None
        rig = CameraRig(left, None)
        if stereo and (root / "cam1").is_dir():
            right, T_B1 = read_sensor(root / "cam1" / "sensor.yaml")
            stamps1, self.right = read_cam_csv(root / "cam1")
            if not np.array_equal(stamps, stamps1):
                raise InputError(f"{root}: cam0 and cam1 timestamps differ")
            rig = CameraRig(left, None, right, np.linalg.inv(T_B1) @ T_B0)
        gt_path = gt if gt is not None else root / "state_groundtruth_estimate0" / "data.csv"
        groundtruth = None
        if gt is not None or gt_path.is_file():
            groundtruth = read_trajectory(gt_path, "euroc", allow_duplicates=True)
        super().__init__(path, rig, stamps / 1e9, groundtruth)

    def _load(self, index: int) -> Frame:
        right = read_image(self.right[index]) if self.right is not None else None
        return Frame(index, float(self.timestamps[index]), read_image(self.left[index]), right)


def _sensor_yaml(cam: PinholeCamera, T_BS: np.ndarray, rate: float | None, name: str) -> str:
    def flow(values: object) -> str:
        return "[" + ", ".join(repr(float(v)) for v in np.ravel(values)) + "]"

    return (
        "%YAML:1.0\n"
        "sensor_type: camera\n"
        f"comment: {name} (written by aeroinspect)\n"
        "T_BS:\n  cols: 4\n  rows: 4\n"
        f"  data: {flow(T_BS)}\n"
        f"rate_hz: {float(rate) if rate else 20.0!r}\n"
        f"resolution: [{cam.size[0]}, {cam.size[1]}]\n"
        "camera_model: pinhole\n"
        f"intrinsics: {flow([cam.fx, cam.fy, cam.cx, cam.cy])}\n"
        "distortion_model: radial-tangential\n"
        f"distortion_coefficients: {flow(cam.distortion)}\n"
    )


class EurocWriter:
    """Writes an EuRoC ASL dataset under ``root/mav0`` frame by frame (lossless PNG, ns
    timestamps); :meth:`finish` adds ``data.csv``, ``sensor.yaml`` per camera (for a stereo
    rig the right camera's ``T_BS`` is ``T_BS_left · T_right_left⁻¹``) and the ground truth.
    ``png_compression`` 0–9: lower writes faster and larger files."""

    def __init__(
        self,
        root: Path,
        rig: CameraRig,
        T_BS_left: np.ndarray | None = None,
        png_compression: int = 3,
    ) -> None:
        self.mav = root / "mav0"
        self.params = (cv2.IMWRITE_PNG_COMPRESSION, png_compression)
        self.rig = rig
        T0 = np.eye(4) if T_BS_left is None else T_BS_left
        self.cams = [("cam0", rig.left, T0)]
        if rig.right is not None and rig.T_right_left is not None:
            self.cams.append(("cam1", rig.right, T0 @ np.linalg.inv(rig.T_right_left)))
        self.rows: list[str] = []

    def add(self, frame: Frame) -> None:
        stamp = round(frame.timestamp * 1e9)
        images = [frame.image] if len(self.cams) == 1 else [frame.image, frame.right]
        for (name, _, _), image in zip(self.cams, images, strict=True):
            if image is None:
                raise InputError(f"frame {frame.index} has no right image for a stereo rig")
            write_image(self.mav / name / "data" / f"{stamp}.png", image, self.params)
        self.rows.append(f"{stamp},{stamp}.png")

    def finish(self, groundtruth: Trajectory | None = None) -> int:
        """Write the index files; returns the frame count."""
        mav = self.mav
        for name, cam, T_BS in self.cams:
            (mav / name).mkdir(parents=True, exist_ok=True)
            body = "#timestamp [ns],filename\n" + "\n".join(self.rows) + "\n"
            (mav / name / "data.csv").write_text(body)
            (mav / name / "sensor.yaml").write_text(_sensor_yaml(cam, T_BS, self.rig.rate, name))
        if groundtruth is not None:
            gt_dir = mav / "state_groundtruth_estimate0"
            gt_dir.mkdir(parents=True, exist_ok=True)
            lines = [
                "#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], "
                "q_RS_y [], q_RS_z []"
            ]
            for t, p, q in zip(
                groundtruth.timestamps, groundtruth.positions, groundtruth.quaternions, strict=True
            ):
                values = (*p, q[3], q[0], q[1], q[2])
                lines.append(f"{round(t * 1e9)}," + ",".join(repr(float(v)) for v in values))
            (gt_dir / "data.csv").write_text("\n".join(lines) + "\n")
        return len(self.rows)


def write_euroc(
    root: Path,
    frames: Iterable[Frame],
    rig: CameraRig,
    groundtruth: Trajectory | None = None,
    T_BS_left: np.ndarray | None = None,
) -> int:
    """Write an EuRoC ASL dataset (see :class:`EurocWriter`); returns the frame count."""
    writer = EurocWriter(root, rig, T_BS_left)
    for frame in frames:
        writer.add(frame)
    return writer.finish(groundtruth)
