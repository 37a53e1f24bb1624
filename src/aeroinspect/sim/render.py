"""The stereo camera in MuJoCo: grey frames as the VO sees them, with optional sensor
noise, blur and a light-level schedule."""

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import mujoco
import numpy as np

# Triton, which torchvision and torch's ONNX exporter import, crashes (SIGSEGV) when it is
# first imported in a process that already holds MuJoCo's EGL context; so it is imported
# here, before any renderer exists, for the learned front end and the detector that may
# run beside the simulator.
import torchvision  # noqa: F401

from aeroinspect.sim.world import VesselWorld


@dataclass(frozen=True)
class ImageEffects:
    """Sensor effects: Gaussian noise σ (grey levels), Gaussian blur σ (px), and a light
    schedule ``light(t)`` multiplying the spotlight (e.g. flicker); seeded."""

    noise: float = 0.0
    blur: float = 0.0
    light: Callable[[float], float] | None = None
    seed: int = 0


def flicker(depth: float = 0.3, hz: float = 2.0) -> Callable[[float], float]:
    """A light schedule oscillating between 1 − depth and 1 at ``hz``."""
    return lambda t: 1.0 - depth * 0.5 * (1.0 + np.sin(2 * np.pi * hz * t))


class StereoCamera:
    """Renders the left and right cameras of the world's UAV. Geom groups 0–2 are drawn
    (the collision envelope, group 3, is not)."""

    def __init__(
        self, model: mujoco.MjModel, world: VesselWorld, effects: ImageEffects = ImageEffects()
    ) -> None:
        rig = world.rig
        self.model, self.rig, self.effects = model, rig, effects
        self._renderer = mujoco.Renderer(model, rig.height, rig.width)
        self._option = mujoco.MjvOption()
        self._option.geomgroup[3] = 0
        self._rng = np.random.default_rng(effects.seed)
        self._spot = model.light("spot").id
        self._diffuse = model.light_diffuse[self._spot].copy()

    def colour(self, data: mujoco.MjData, camera: str = "left") -> np.ndarray:
        """``(H, W, 3) uint8`` RGB, without sensor effects."""
        if self.effects.light is not None:
            self.model.light_diffuse[self._spot] = self._diffuse * self.effects.light(data.time)
        self._renderer.update_scene(data, camera=camera, scene_option=self._option)
        return self._renderer.render()

    def _grey(self, rgb: np.ndarray) -> np.ndarray:
        grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        e = self.effects
        if e.blur > 0:
            grey = cv2.GaussianBlur(grey, (0, 0), e.blur)
        if e.noise > 0:
            noisy = grey + self._rng.normal(0.0, e.noise, grey.shape)
            grey = np.clip(np.rint(noisy), 0, 255).astype(np.uint8)
        return grey

    def pair(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Left grey, right grey (with sensor effects) and the left colour frame."""
        left = self.colour(data, "left")
        right = self.colour(data, "right")
        return self._grey(left), self._grey(right), left

    def segmentation(
        self, data: mujoco.MjData, camera: str = "left", hide: tuple[int, ...] = ()
    ) -> np.ndarray:
        """``(H, W) int32`` the geom id seen at each pixel (−1: nothing); the geom groups
        in ``hide`` are left out (the world's pipes and bars are group 1, the UAV's own
        frame and propellers group 2)."""
        option = self._option
        if hide:
            option = mujoco.MjvOption()
            option.geomgroup[3] = 0
            for group in hide:
                option.geomgroup[group] = 0
        self._renderer.enable_segmentation_rendering()
        try:
            self._renderer.update_scene(data, camera=camera, scene_option=option)
            seg = self._renderer.render()
        finally:
            self._renderer.disable_segmentation_rendering()
        ids = seg[..., 0].astype(np.int32)
        ids[seg[..., 1] != int(mujoco.mjtObj.mjOBJ_GEOM)] = -1
        return ids

    def close(self) -> None:
        self._renderer.close()
