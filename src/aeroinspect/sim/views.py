"""Training images for the learned keypoints from the simulator: views of the vessel from
random poses under random light (``aeroinspect keypoints images --kind vessel``)."""

from collections.abc import Iterator

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from aeroinspect.sim.scene import Simulation
from aeroinspect.sim.world import PLATES, VesselConfig


def vessel_views(
    n: int,
    seed: int = 0,
    size: tuple[int, int] = (320, 240),
    worlds: int = 4,
    plates: tuple[str, ...] = PLATES,
) -> Iterator[np.ndarray]:
    """``n`` grey ``(H, W) uint8`` views of the simulated vessel (``size`` = (W, H)) from
    random poses inside it — along the whole length, off the axis, looking anywhere with
    pitch ±35° and roll ±20° — with the spotlight at 0.5–6× its default (dark) level.
    The views are spread over ``worlds`` vessels with different surface textures, their
    plate texturings taken in turn from ``plates`` (``("tiled",)``: the views rendered
    before session 43, when every vessel was tiled)."""
    rng = np.random.default_rng(seed)
    per_world = -(-n // worlds)
    made = 0
    for w in range(worlds):
        light = float(rng.uniform(0.5, 6.0))
        vessel = VesselConfig(seed=seed * 101 + w, light=light, plates=plates[w % len(plates)])
        with Simulation(vessel) as sim:
            for _ in range(min(per_world, n - made)):
                T = np.eye(4)
                r, phi = 0.7 * np.sqrt(rng.random()), rng.uniform(0, 2 * np.pi)
                T[:3, 3] = (rng.uniform(0.6, 6.4), r * np.cos(phi), r * np.sin(phi))
                angles = (rng.uniform(-20, 20), rng.uniform(-35, 35), rng.uniform(0, 360))
                T[:3, :3] = Rotation.from_euler("xyz", angles, degrees=True).as_matrix()
                sim.set_pose(T)
                grey = cv2.cvtColor(sim.camera.colour(sim.data), cv2.COLOR_RGB2GRAY)
                made += 1
                yield cv2.resize(grey, size, interpolation=cv2.INTER_AREA)
