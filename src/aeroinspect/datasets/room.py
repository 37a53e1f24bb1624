"""A rendered stereo sequence with known poses: a box room whose walls carry photographs.

Each pixel's ray is intersected with the six faces of the room; the face's texture (one
photograph per face, tiled over it) is sampled with one ``cv2.remap`` through a texture
atlas. Deterministic; no lighting model (what the photographs show is what the camera sees).
"""

from collections.abc import Sequence as Seq
from pathlib import Path

import cv2
import numpy as np

from aeroinspect.camera import CameraRig, PinholeCamera
from aeroinspect.datasets.base import Frame, Sequence
from aeroinspect.errors import InputError
from aeroinspect.trajectory import Trajectory

TILE = 512  # texture side in the atlas (px)


class Room:
    """An axis-aligned room ``[0, X] × [0, Y] × [0, Z]`` (metres, z up) with ``textures``
    (at least one grey image; faces cycle through them), ``tile`` metres per texture tile."""

    def __init__(
        self,
        textures: Seq[np.ndarray],
        size: tuple[float, float, float] = (8.0, 6.0, 3.0),
        tile: float = 1.5,
    ) -> None:
        self.size = np.asarray(size, np.float64)
        self.tile = tile
        faces = [
            cv2.resize(textures[i % len(textures)], (TILE, TILE), interpolation=cv2.INTER_AREA)
            for i in range(6)
        ]
        self.atlas = np.hstack(faces).astype(np.uint8)
        self._rays: dict[tuple, np.ndarray] = {}

    def render(self, K: np.ndarray, size: tuple[int, int], T_wc: np.ndarray) -> np.ndarray:
        """The grey image seen by a pinhole camera (x right, y down, z forward) at ``T_wc``."""
        w, h = size
        key = (w, h, *K.ravel().tolist())
        if key not in self._rays:
            u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
            rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
            self._rays[key] = rays.reshape(-1, 3)
        d = self._rays[key] @ T_wc[:3, :3].T
        o = T_wc[:3, 3]
        best_t = np.full(len(d), np.inf)
        face = np.zeros(len(d), np.int64)
        with np.errstate(divide="ignore", invalid="ignore"):
            for axis in range(3):
                for side, bound in enumerate((0.0, self.size[axis])):
                    t = (bound - o[axis]) / d[:, axis]
                    hit = (t > 1e-6) & (t < best_t)
                    best_t[hit] = t[hit]
                    face[hit] = 2 * axis + side
        p = o + d * best_t[:, None]
        a = np.where(face // 2 == 0, p[:, 1], p[:, 0])  # in-face coordinates
        b = np.where(face // 2 == 2, p[:, 1], p[:, 2])
        tx = np.mod(a / self.tile, 1.0) * (TILE - 1) + face * TILE
        ty = (1.0 - np.mod(b / self.tile, 1.0)) * (TILE - 1)  # texture rows run downwards
        image = cv2.remap(
            self.atlas,
            tx.reshape(h, w).astype(np.float32),
            ty.reshape(h, w).astype(np.float32),
            cv2.INTER_LINEAR,
            borderMode=cv2.BORDER_REFLECT,
        )
        return image


def loop_path(
    frames: int = 300,
    rate: float = 20.0,
    centre=(4.0, 3.0, 1.5),
    radii=(2.0, 1.3),
    yaw_total: float = np.pi,
) -> tuple[np.ndarray, np.ndarray]:
    """Timestamps and camera-to-world poses along part of an ellipse, the camera looking
    outwards and turning by ``yaw_total`` in all."""
    t = np.arange(frames) / rate
    s = np.linspace(0.0, yaw_total, frames)
    poses = np.tile(np.eye(4), (frames, 1, 1))
    cx, cy, cz = centre
    for i, a in enumerate(s):
        pos = np.array(
            [cx + radii[0] * np.cos(a), cy + radii[1] * np.sin(a), cz + 0.2 * np.sin(2 * a)]
        )
        forward = np.array([np.cos(a), np.sin(a), 0.0])
        down = np.array([0.0, 0.0, -1.0])
        right = np.cross(down, forward)
        poses[i, :3, :3] = np.stack([right, down, forward], axis=1)  # camera axes in world
        poses[i, :3, 3] = pos
    return t, poses


class RoomSequence(Sequence):
    """A rectified stereo sequence rendered in a :class:`Room` along known poses; optionally
    darkened (``gain``) with Gaussian noise (``noise_sigma``, seeded per frame)."""

    kind = "synthetic"

    def __init__(
        self,
        room: Room,
        camera: PinholeCamera,
        baseline: float,
        timestamps: np.ndarray,
        poses: np.ndarray,
        gain: float = 1.0,
        noise_sigma: float = 0.0,
        seed: int = 0,
    ) -> None:
        T = np.eye(4)
        T[0, 3] = -baseline
        super().__init__(
            Path("<room>"),
            CameraRig(camera, None, camera, T),
            timestamps,
            Trajectory.from_matrices(timestamps, poses),
        )
        self.room, self.poses, self.baseline = room, poses, baseline
        self.gain, self.noise_sigma, self.seed = gain, noise_sigma, seed

    def _shade(self, image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        if self.gain == 1.0 and self.noise_sigma == 0.0:
            return image
        out = image * self.gain + rng.normal(0.0, self.noise_sigma, image.shape)
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)

    def _load(self, index: int) -> Frame:
        cam = self.rig.left
        T_left = self.poses[index]
        offset = np.eye(4)
        offset[0, 3] = self.baseline
        rng = np.random.default_rng(self.seed + index)
        left = self._shade(self.room.render(cam.K, cam.size, T_left), rng)
        right = self._shade(self.room.render(cam.K, cam.size, T_left @ offset), rng)
        return Frame(index, float(self.timestamps[index]), left, right)


def default_textures(data: Path) -> list[np.ndarray]:
    """Five real photographs from ../shared/data to paper the room (histogram-equalised)."""
    folders = (
        "lowlight_lime_real/images",
        "tum_rgbd_snippets/fr2_desk_10hz_20f/rgb",
        "kitti_odom_snippets/KITTI_sequence_1/image_l",
        "euroc_v101_micro/mav0/cam0/data",
    )
    files = sorted((data / folders[0]).glob("*.png"))[:2]
    files += [sorted((data / f).glob("*.png"))[0] for f in folders[1:] if (data / f).is_dir()]
    if not files:
        raise InputError(f"{data}: none of the photographs used as wall textures were found")
    return [cv2.equalizeHist(cv2.imread(str(f), cv2.IMREAD_GRAYSCALE)) for f in files]


def photo_room(data: Path, gain: float = 1.0, noise: float = 0.0) -> RoomSequence:
    """The rendered room of the VO tests and the accuracy benchmark: papered with
    :func:`default_textures`, 300 frames at 20 Hz along :func:`loop_path` (180° of yaw,
    5.3 m), 752×480 at f = 376 px, 5 cm baseline; ``gain``/``noise`` darken it."""
    t, poses = loop_path(frames=300, rate=20.0, yaw_total=np.pi)
    camera = PinholeCamera(376.0, 376.0, 376.0, 240.0, (752, 480))
    return RoomSequence(Room(default_textures(data)), camera, 0.05, t, poses, gain, noise)
