"""A loaded vessel world: MuJoCo model and data, the stereo camera, poses, collisions."""

from dataclasses import dataclass

import mujoco
import numpy as np
from scipy.spatial.transform import Rotation

from aeroinspect.features import FRONTENDS, FrontEndRunner, ORBConfig, stereo_match
from aeroinspect.sim.render import ImageEffects, StereoCamera
from aeroinspect.sim.world import VesselConfig, VesselWorld, build_world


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
        runner = FrontEndRunner(FRONTENDS[name], ORBConfig())
        el, fl = runner(left)
        er, fr = runner(right)
        matches = stereo_match(fl, fr, el, er, runner.extractor)
        rows.append(FeatureRow(name, len(fl), len(fr), len(matches), float(left.mean())))
    return rows
