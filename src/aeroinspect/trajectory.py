"""Trajectories (camera-to-world poses with timestamps) and their file formats.

Formats: TUM (``timestamp tx ty tz qx qy qz qw``), EuRoC ASL state csv (ns timestamps,
``p_x p_y p_z q_w q_x q_y q_z …``) and KITTI poses (12 numbers a line, the top 3×4 of the
pose, timestamps from a times file or an assumed rate). Readers check every line and
name the file and line of the first problem.
"""

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from aeroinspect.errors import InputError, read_text

FORMATS = ("tum", "euroc", "kitti")


@dataclass(frozen=True)
class Trajectory:
    """``timestamps (N,)`` seconds, increasing; ``positions (N, 3)``;
    ``quaternions (N, 4)`` unit, in TUM order (x, y, z, w). Poses are camera (or body) to
    world."""

    timestamps: np.ndarray
    positions: np.ndarray
    quaternions: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.timestamps)
        if self.positions.shape != (n, 3) or self.quaternions.shape != (n, 4):
            raise ValueError("timestamps, positions (N, 3) and quaternions (N, 4) disagree")

    def __len__(self) -> int:
        return len(self.timestamps)

    @classmethod
    def from_matrices(cls, timestamps: np.ndarray, poses: np.ndarray) -> "Trajectory":
        """From ``(N, 4, 4)`` (or ``(N, 3, 4)``) pose matrices."""
        quats = Rotation.from_matrix(poses[:, :3, :3]).as_quat()
        return cls(np.asarray(timestamps, np.float64), poses[:, :3, 3].astype(np.float64), quats)

    def matrices(self) -> np.ndarray:
        """``(N, 4, 4)`` pose matrices."""
        out = np.tile(np.eye(4), (len(self), 1, 1))
        out[:, :3, :3] = Rotation.from_quat(self.quaternions).as_matrix()
        out[:, :3, 3] = self.positions
        return out

    def path_length(self) -> float:
        """Metres travelled: the sum of the steps between consecutive positions."""
        return float(np.linalg.norm(np.diff(self.positions, axis=0), axis=1).sum())

    def between(self, start: float, end: float) -> "Trajectory":
        """The poses with timestamps in [start, end]."""
        keep = (self.timestamps >= start) & (self.timestamps <= end)
        return Trajectory(self.timestamps[keep], self.positions[keep], self.quaternions[keep])


def _rows(
    path: Path, columns: tuple[int, ...], delimiter: str | None
) -> list[tuple[int, list[float]]]:
    rows = []
    for number, line in enumerate(read_text(path).splitlines(), start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        fields = [f for f in (text.split(delimiter) if delimiter else text.split()) if f.strip()]
        if len(fields) not in columns:
            wanted = " or ".join(map(str, columns))
            raise InputError(f"{path}:{number}: {len(fields)} columns, expected {wanted}")
        try:
            values = [float(f) for f in fields]
        except ValueError:
            raise InputError(f"{path}:{number}: not a number in {text[:60]!r}") from None
        if not all(math.isfinite(v) for v in values):
            raise InputError(f"{path}:{number}: NaN or infinite value")
        rows.append((number, values))
    if not rows:
        raise InputError(f"{path}: no poses in the file")
    return rows


def _check_times(
    path: Path, numbers: list[int], stamps: np.ndarray, allow_duplicates: bool = False
) -> None:
    steps = np.diff(stamps)
    bad = np.flatnonzero(steps < 0 if allow_duplicates else steps <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        if steps[bad[0]] == 0:
            raise InputError(
                f"{path}:{numbers[i]}: duplicate timestamp {float(stamps[i])!r}; pass "
                "--allow-duplicate-stamps to keep both poses (as evo does)"
            )
        raise InputError(
            f"{path}:{numbers[i]}: unsorted timestamp {float(stamps[i])!r} "
            f"(after {float(stamps[i - 1])!r})"
        )


def _unit(path: Path, numbers: list[int], quats: np.ndarray) -> np.ndarray:
    norms = np.linalg.norm(quats, axis=1)
    bad = np.flatnonzero(norms < 1e-6)
    if bad.size:
        raise InputError(f"{path}:{numbers[bad[0]]}: zero quaternion")
    # renormalise only what is not unit already, so written values read back bit for bit
    off = np.abs(norms - 1.0) > 1e-9
    quats = quats.copy()
    quats[off] /= norms[off, None]
    return quats


def read_tum(path: Path, allow_duplicates: bool = False) -> Trajectory:
    """A TUM trajectory file. Repeated timestamps are an error unless ``allow_duplicates``
    (real ground truth has them: TUM fr2/desk repeats one mocap stamp)."""
    rows = _rows(path, (8,), None)
    numbers = [n for n, _ in rows]
    data = np.array([v for _, v in rows])
    _check_times(path, numbers, data[:, 0], allow_duplicates)
    return Trajectory(data[:, 0], data[:, 1:4], _unit(path, numbers, data[:, 4:8]))


def read_euroc_csv(path: Path, allow_duplicates: bool = False) -> Trajectory:
    """An EuRoC ground-truth csv (``state_groundtruth_estimate0/data.csv`` or the
    ``*_asl.csv`` files): ns timestamp, position, quaternion w x y z, then anything."""
    rows = []
    for number, line in enumerate(read_text(path).splitlines(), start=1):
        text = line.strip()
        if not text or text.startswith("#"):
            continue
        fields = text.split(",")
        if len(fields) < 8:
            raise InputError(f"{path}:{number}: {len(fields)} columns, expected at least 8")
        try:
            stamp = int(fields[0])
            values = [float(f) for f in fields[1:8]]
        except ValueError:
            raise InputError(f"{path}:{number}: not a number in {text[:60]!r}") from None
        if not all(math.isfinite(v) for v in values):
            raise InputError(f"{path}:{number}: NaN or infinite value")
        rows.append((number, stamp, values))
    if not rows:
        raise InputError(f"{path}: no poses in the file")
    numbers = [n for n, _, _ in rows]
    stamps_ns = np.array([s for _, s, _ in rows], dtype=np.int64)
    data = np.array([v for _, _, v in rows])
    _check_times(path, numbers, stamps_ns.astype(np.float64), allow_duplicates)
    quats = _unit(path, numbers, data[:, [4, 5, 6, 3]])
    return Trajectory(stamps_ns / 1e9, data[:, 0:3], quats)


def read_kitti(path: Path, times: Path | None = None, fps: float = 10.0) -> Trajectory:
    """KITTI poses (3×4 a line); timestamps from ``times`` (one per line) or i / ``fps``."""
    rows = _rows(path, (12,), None)
    numbers = [n for n, _ in rows]
    poses = np.array([v for _, v in rows]).reshape(-1, 3, 4)
    if times is not None:
        stamps = np.array([v[0] for _, v in _rows(times, (1,), None)])
        if len(stamps) != len(poses):
            raise InputError(f"{times}: {len(stamps)} timestamps for {len(poses)} poses in {path}")
        _check_times(times, [n for n, _ in _rows(times, (1,), None)], stamps)
    else:
        stamps = np.arange(len(poses)) / fps
    det = np.linalg.det(poses[:, :, :3])
    bad = np.flatnonzero(np.abs(det - 1.0) > 1e-3)
    if bad.size:
        raise InputError(
            f"{path}:{numbers[bad[0]]}: rotation part is not a rotation (det {det[bad[0]]:.4f})"
        )
    return Trajectory.from_matrices(stamps, poses)


def read_trajectory(
    path: Path,
    fmt: str,
    times: Path | None = None,
    fps: float = 10.0,
    allow_duplicates: bool = False,
) -> Trajectory:
    """Read ``path`` in ``fmt``: ``tum``, ``euroc`` (a ``.csv`` is EuRoC's ground-truth csv,
    anything else TUM, as evo reads an EuRoC run) or ``kitti``."""
    if fmt == "tum":
        return read_tum(path, allow_duplicates)
    if fmt == "euroc":
        if path.suffix == ".csv":
            return read_euroc_csv(path, allow_duplicates)
        return read_tum(path, allow_duplicates)
    if fmt == "kitti":
        return read_kitti(path, times, fps)
    raise InputError(f"unknown trajectory format {fmt!r}; choose one of {', '.join(FORMATS)}")


def write_tum(path: Path, trajectory: Trajectory) -> None:
    """Write a TUM file; values as shortest round-trip decimals, so reading gives them back
    exactly. Written to a temporary name first, then renamed."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.partial")
    with tmp.open("w") as handle:
        handle.write("# timestamp tx ty tz qx qy qz qw\n")
        for t, p, q in zip(
            trajectory.timestamps, trajectory.positions, trajectory.quaternions, strict=True
        ):
            handle.write(" ".join(repr(float(v)) for v in (t, *p, *q)) + "\n")
    os.replace(tmp, path)
