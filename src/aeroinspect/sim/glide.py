"""Scripted passes through the vessel, rendered open loop (no controller, no odometry in
the loop), so that every front end can be compared on the very same frames: a glide at a
constant velocity and yaw rate, or a route through poses (:class:`Route`; the loop
mission of :func:`loop_route`, for loop closure). Written as an EuRoC stereo dataset with
the true left-camera poses."""

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from aeroinspect.camera import CameraRig, PinholeCamera
from aeroinspect.datasets.base import Frame
from aeroinspect.datasets.euroc import EurocWriter
from aeroinspect.sim.render import ImageEffects
from aeroinspect.sim.scene import Simulation
from aeroinspect.sim.vehicle import StereoRig
from aeroinspect.sim.world import VesselConfig
from aeroinspect.trajectory import Trajectory


@dataclass(frozen=True)
class Glide:
    """Start position (m, world), heading (deg about z; 0 looks down the vessel's +x),
    velocity (m/s, world), yaw rate (deg/s), and the frame count at the rig's rate."""

    start: tuple[float, float, float] = (1.0, 0.0, 0.0)
    heading: float = 0.0
    velocity: tuple[float, float, float] = (0.25, 0.05, 0.0)
    yaw_rate: float = 4.0
    frames: int = 60


def stereo_rig() -> CameraRig:
    """The simulated stereo camera as a :class:`CameraRig` (rectified, 5 cm baseline)."""
    rig = StereoRig()
    cam = PinholeCamera(rig.focal, rig.focal, rig.cx, rig.cy, (rig.width, rig.height))
    T_right_left = np.eye(4)
    T_right_left[0, 3] = -rig.baseline
    return CameraRig(cam, rig.rate, cam, T_right_left)


@dataclass(frozen=True)
class Route:
    """Body poses ``(x, y, z, yaw°)`` flown in turn: each leg at ``speed`` (m/s) and
    ``yaw_rate`` (°/s), whichever takes longer, position and yaw both linear in time."""

    poses: tuple[tuple[float, float, float, float], ...]
    speed: float = 0.35
    yaw_rate: float = 30.0

    def legs(self) -> np.ndarray:
        """Each leg's duration (s)."""
        p = np.asarray(self.poses, float)
        dist = np.linalg.norm(np.diff(p[:, :3], axis=0), axis=1)
        turn = np.abs(np.diff(p[:, 3]))
        return np.maximum(dist / self.speed, turn / self.yaw_rate)

    def length(self) -> float:
        """Path length (m)."""
        p = np.asarray(self.poses, float)[:, :3]
        return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())

    def frames(self, rate: float) -> int:
        return int(self.legs().sum() * rate) + 1

    def pose(self, t: float) -> np.ndarray:
        """The body pose (4×4) at time ``t``."""
        p = np.asarray(self.poses, float)
        ends = np.cumsum(self.legs())
        k = min(int(np.searchsorted(ends, t, side="right")), len(ends) - 1)
        start = ends[k] - self.legs()[k]
        a = float(np.clip((t - start) / max(self.legs()[k], 1e-9), 0.0, 1.0))
        x = (1 - a) * p[k] + a * p[k + 1]
        T = np.eye(4)
        T[:3, 3] = x[:3]
        T[:3, :3] = Rotation.from_euler("z", x[3], degrees=True).as_matrix()
        return T


def loop_route(
    laps: int = 4,
    box: tuple[float, float, float, float] = (0.9, 4.9, -0.5, 0.5),
    height: float = 0.0,
    speed: float = 0.35,
    yaw_rate: float = 30.0,
) -> Route:
    """The loop mission: ``laps`` rounds of the rectangle x0..x1 × y0..y1 looking along
    each side in turn (yawing on the spot at the corners), back to the start each lap
    (laps × 10 m by default)."""
    x0, x1, y0, y1 = box
    poses = [(x0, y0, height, 0.0)]
    for lap in range(laps):
        yaw = 360.0 * lap
        for x, y, turn in ((x1, y0, 90), (x1, y1, 90), (x0, y1, 90), (x0, y0, 90)):
            poses.append((x, y, height, yaw))
            yaw += turn
            poses.append((x, y, height, yaw))
    return Route(tuple(poses), speed, yaw_rate)


def render_glide(
    root: Path,
    glide: Glide = Glide(),
    vessel: VesselConfig = VesselConfig(),
    effects: ImageEffects = ImageEffects(),
) -> int:
    """Render the glide into the EuRoC folder ``root``; returns the frame count."""

    def pose(t: float) -> np.ndarray:
        T = np.eye(4)
        T[:3, 3] = np.asarray(glide.start) + t * np.asarray(glide.velocity)
        yaw = glide.heading + glide.yaw_rate * t
        T[:3, :3] = Rotation.from_euler("z", yaw, degrees=True).as_matrix()
        return T

    return _render(root, pose, glide.frames, vessel, effects)


def render_route(
    root: Path,
    route: Route,
    vessel: VesselConfig = VesselConfig(),
    effects: ImageEffects = ImageEffects(),
    progress: Callable[[], None] | None = None,
) -> int:
    """Render the route into the EuRoC folder ``root``; returns the frame count."""
    return _render(root, route.pose, route.frames(StereoRig().rate), vessel, effects, progress)


def _render(
    root: Path,
    pose: Callable[[float], np.ndarray],
    frames: int,
    vessel: VesselConfig,
    effects: ImageEffects,
    progress: Callable[[], None] | None = None,
) -> int:
    rate = StereoRig().rate
    writer = EurocWriter(root, stereo_rig())
    times, poses = [], []
    with Simulation(vessel, tuple(pose(0.0)[:3, 3]), effects) as sim:
        for i in range(frames):
            t = i / rate
            sim.set_pose(pose(t))
            sim.data.time = t
            left, right, _ = sim.camera.pair(sim.data)
            writer.add(Frame(i, t, left, right))
            times.append(t)
            poses.append(sim.camera_pose())
            if progress is not None:
                progress()
    return writer.finish(Trajectory.from_matrices(np.array(times), np.array(poses)))
