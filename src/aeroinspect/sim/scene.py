"""A loaded vessel world: MuJoCo model and data, the stereo camera, poses, collisions."""

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from aeroinspect.features import FRONTENDS, ORBConfig, make_runner, stereo_match
from aeroinspect.sim.render import ImageEffects, StereoCamera
from aeroinspect.sim.world import CorrosionPatch, VesselConfig, VesselWorld, build_world


class Simulation:
    """The world, its physics state and its camera. Use as a context manager (the
    renderer holds an OpenGL context)."""

    def __init__(
        self,
        config: VesselConfig = VesselConfig(),
        start: tuple[float, float, float] = (1.0, 0.0, 0.0),
        effects: ImageEffects = ImageEffects(),
    ) -> None:
        self.world: VesselWorld = build_world(config, start)
        self.model = mujoco.MjModel.from_xml_string(self.world.xml, self.world.assets)
        self.data = mujoco.MjData(self.model)
        mujoco.mj_forward(self.model, self.data)
        self.camera = StereoCamera(self.model, self.world, effects)
        self._uav_geoms = {
            i
            for i in range(self.model.ngeom)
            if self.model.geom_bodyid[i] == self.model.body("uav").id
        }

    def __enter__(self) -> "Simulation":
        return self

    def __exit__(self, *exc: object) -> None:
        self.camera.close()

    @property
    def dt(self) -> float:
        return float(self.model.opt.timestep)

    def hover(self) -> None:
        """Motors spun up to hover thrust (their lag state too), the UAV at rest."""
        thrust = self.world.airframe.mass * 9.81 / 4
        self.data.ctrl[:] = thrust
        self.data.act[:] = thrust
        self.data.qvel[:] = 0.0
        mujoco.mj_forward(self.model, self.data)

    def step(self, thrusts: np.ndarray) -> None:
        """One physics step with rotor thrust commands (N; limited by the actuators)."""
        self.data.ctrl[:] = thrusts
        mujoco.mj_step(self.model, self.data)

    def sensors(self) -> tuple[np.ndarray, np.ndarray]:
        """True specific force (m/s²) and body rates (rad/s) at the IMU, body frame."""
        return self.data.sensor("accel").data.copy(), self.data.sensor("gyro").data.copy()

    def set_pose(self, T_wb: np.ndarray) -> None:
        """Place the UAV (body to world) and update the kinematics."""
        x, y, z, w = Rotation.from_matrix(T_wb[:3, :3]).as_quat()
        self.data.qpos[:3] = T_wb[:3, 3]
        self.data.qpos[3:7] = [w, x, y, z]
        mujoco.mj_forward(self.model, self.data)

    def body_pose(self) -> np.ndarray:
        """The UAV's true pose (body to world), 4×4."""
        T = np.eye(4)
        body = self.data.body("uav")
        T[:3, :3] = body.xmat.reshape(3, 3)
        T[:3, 3] = body.xpos
        return T

    def camera_pose(self, right: bool = False) -> np.ndarray:
        """True pose of the left (or right) camera (OpenCV axes) in the world, 4×4."""
        return self.body_pose() @ self.world.rig.T_body_cam(right)

    def collision(self) -> str | None:
        """The name of a vessel geom the UAV touches, or None."""
        for c in self.data.contact[: self.data.ncon]:
            a, b = int(c.geom1), int(c.geom2)
            if (a in self._uav_geoms) != (b in self._uav_geoms):
                other = b if a in self._uav_geoms else a
                return self.model.geom(other).name
        return None


@dataclass(frozen=True)
class FeatureRow:
    frontend: str
    left_points: int
    right_points: int
    good_matches: int
    mean_grey: float


def stereo_features(
    left: np.ndarray, right: np.ndarray, frontends: tuple[str, ...] = ("orb", "agcwd", "afe")
) -> list[FeatureRow]:
    """The experiment of the thesis' Table 3.1 on one rectified stereo pair: ORB points in
    each image and good stereo matches (row search, SAD refinement, outlier rejection)
    per front end."""
    rows = []
    for name in frontends:
        runner = make_runner(FRONTENDS[name], ORBConfig())
        el, fl = runner(left)
        er, fr = runner(right)
        matches = stereo_match(fl, fr, el, er, runner.extractor)
        rows.append(FeatureRow(name, len(fl), len(fr), len(matches), float(left.mean())))
    return rows


@dataclass(frozen=True)
class ProjectedPatch:
    """A corrosion patch as the camera sees it: its index, class and image box
    (x0, y0, x1, y1), clipped to the image; ``fraction``: share of its corners in view."""

    index: int
    kind: str
    box: tuple[float, float, float, float]
    fraction: float
    distance: float


def project_patches(
    patches: list[CorrosionPatch], T_wc: np.ndarray, K: np.ndarray, size: tuple[int, int]
) -> list[ProjectedPatch]:
    """The patches in front of the camera (OpenCV axes, ``T_wc`` camera to world) whose
    front face looks at it, with their projected boxes. Occlusion is not checked."""
    w, h = size
    T_cw = np.linalg.inv(T_wc)
    out = []
    for i, p in enumerate(patches):
        to_cam = T_wc[:3, 3] - p.centre
        if to_cam @ p.normal <= 0:
            continue  # seen from behind the shell
        pts = np.vstack([p.corners(), p.centre]) @ T_cw[:3, :3].T + T_cw[:3, 3]
        if np.any(pts[:, 2] <= 0.05):
            continue
        uv = pts[:, :2] / pts[:, 2:3] * [K[0, 0], K[1, 1]] + [K[0, 2], K[1, 2]]
        inside = (uv[:4, 0] >= 0) & (uv[:4, 0] < w) & (uv[:4, 1] >= 0) & (uv[:4, 1] < h)
        x0, y0 = np.clip(uv[:4].min(axis=0), 0, [w - 1, h - 1])
        x1, y1 = np.clip(uv[:4].max(axis=0), 0, [w - 1, h - 1])
        if x1 - x0 < 1 or y1 - y0 < 1:
            continue
        box = (float(x0), float(y0), float(x1), float(y1))
        out.append(ProjectedPatch(i, p.kind, box, float(inside.mean()), float(pts[4, 2])))
    return out
