"""A scripted pass through the vessel, rendered open loop: the UAV glides at a constant
velocity and yaw rate (no controller, no odometry in the loop), so that every front end
can be compared on the very same frames. Written as an EuRoC stereo dataset with the
true left-camera poses."""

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


def render_glide(
    root: Path,
    glide: Glide = Glide(),
    vessel: VesselConfig = VesselConfig(),
    effects: ImageEffects = ImageEffects(),
) -> int:
    """Render the glide into the EuRoC folder ``root``; returns the frame count."""
    rate = StereoRig().rate
    writer = EurocWriter(root, stereo_rig())
    times, poses = [], []
    with Simulation(vessel, glide.start, effects) as sim:
        for i in range(glide.frames):
            t = i / rate
            T = np.eye(4)
            T[:3, 3] = np.asarray(glide.start) + t * np.asarray(glide.velocity)
            yaw = glide.heading + glide.yaw_rate * t
            T[:3, :3] = Rotation.from_euler("z", yaw, degrees=True).as_matrix()
            sim.set_pose(T)
            sim.data.time = t
            left, right, _ = sim.camera.pair(sim.data)
            writer.add(Frame(i, t, left, right))
            times.append(t)
            poses.append(sim.camera_pose())
    return writer.finish(Trajectory.from_matrices(np.array(times), np.array(poses)))
