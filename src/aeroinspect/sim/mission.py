"""Missions: waypoints with headings, the thesis' default (a square path inspecting the
shell, then a helix around the pipes), YAML files, and the waypoint manager that follows
them on the *estimated* pose."""

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from aeroinspect.config import load_yaml
from aeroinspect.errors import ConfigError
from aeroinspect.sim.control import PositionSetpoint


@dataclass(frozen=True)
class Waypoint:
    position: np.ndarray
    yaw: float  # rad, about world z; 0 looks along +x


@dataclass(frozen=True)
class Mission:
    name: str
    start: np.ndarray
    start_yaw: float
    waypoints: tuple[Waypoint, ...]
    acceptance: float = 0.15  # m, on the estimated position
    cruise: float = 0.35  # m/s
    yaw_rate: float = np.radians(30.0)  # rad/s, heading slew

    def plan(self) -> np.ndarray:
        """``(N + 1, 3)`` the planned polyline: start, then every waypoint."""
        return np.vstack([self.start, *[w.position for w in self.waypoints]])

    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.plan(), axis=0), axis=1).sum())


def square_then_helix(
    square: tuple[float, float, float, float] = (1.3, 3.7, -0.45, 0.45),
    height: float = 0.0,
    helix_centre: tuple[float, float] = (5.35, 0.0),
    helix_radius: float = 0.7,
    helix_z: tuple[float, float] = (-0.25, 0.25),
    turns: float = 1.0,
    helix_points: int = 16,
) -> Mission:
    """The default mission: from (x0, 0, height) a square x0..x1 × y0..y1 looking along
    the vessel, then a helix around the pipes looking at their centre."""
    x0, x1, y0, y1 = square
    corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1), (x0, y0)]
    wps = [Waypoint(np.array([x, y, height]), 0.0) for x, y in corners]
    cx, cy = helix_centre
    angles = np.pi + np.linspace(0.0, 2 * np.pi * turns, int(helix_points * turns) + 1)
    zs = np.linspace(helix_z[0], helix_z[1], len(angles))
    for a, z in zip(angles, zs, strict=True):
        p = np.array([cx + helix_radius * np.cos(a), cy + helix_radius * np.sin(a), z])
        wps.append(Waypoint(p, float(np.arctan2(cy - p[1], cx - p[0]))))
    return Mission("default", np.array([x0, 0.0, height]), 0.0, tuple(wps))


MISSIONS = {"default": square_then_helix}


def load_mission(name_or_path: str) -> Mission:
    """A built-in mission by name, or a YAML file::

    start: [1.3, 0.0, 0.0]
    start_yaw: 0            # degrees
    acceptance: 0.15        # optional
    cruise: 0.35            # optional
    waypoints:
      - [x, y, z, yaw_degrees]
    """
    if name_or_path in MISSIONS:
        return MISSIONS[name_or_path]()
    path = Path(name_or_path)
    if not path.suffix:
        raise ConfigError(f"unknown mission {name_or_path!r}; built in: {', '.join(MISSIONS)}")
    data = load_yaml(path)
    try:
        start = np.asarray(data["start"], float)
        wps = tuple(
            Waypoint(np.asarray(w[:3], float), float(np.radians(w[3]))) for w in data["waypoints"]
        )
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ConfigError(
            f"{path}: a mission needs start [x, y, z] and waypoints [x, y, z, yaw]: {exc}"
        ) from None
    if start.shape != (3,) or not wps or any(w.position.shape != (3,) for w in wps):
        raise ConfigError(f"{path}: start and every waypoint need three coordinates")
    return Mission(
        path.stem,
        start,
        float(np.radians(data.get("start_yaw", 0.0))),
        wps,
        float(data.get("acceptance", 0.15)),
        float(data.get("cruise", 0.35)),
    )


class WaypointManager:
    """Issues the current waypoint as the set-point (heading slewed at ``yaw_rate``) and
    advances when the *estimated* position is within ``acceptance`` of it."""

    def __init__(self, mission: Mission) -> None:
        self.mission = mission
        self.index = 0
        self.reached: list[float] = []
        self._yaw = mission.start_yaw

    @property
    def done(self) -> bool:
        return self.index >= len(self.mission.waypoints)

    def __call__(self, t: float, position: np.ndarray, dt: float) -> PositionSetpoint:
        m = self.mission
        if (
            not self.done
            and np.linalg.norm(position - m.waypoints[self.index].position) < m.acceptance
        ):
            self.reached.append(t)
            self.index += 1
        wp = m.waypoints[min(self.index, len(m.waypoints) - 1)]
        err = np.angle(np.exp(1j * (wp.yaw - self._yaw)))
        self._yaw += float(np.clip(err, -m.yaw_rate * dt, m.yaw_rate * dt))
        return PositionSetpoint(wp.position.copy(), self._yaw)


def distance_to_plan(points: np.ndarray, plan: np.ndarray) -> np.ndarray:
    """For each point ``(N, 3)``, the distance to the nearest segment of the polyline."""
    a, b = plan[:-1], plan[1:]
    ab = b - a
    t = np.einsum("nsk,sk->ns", points[:, None, :] - a[None], ab) / np.maximum(
        np.einsum("sk,sk->s", ab, ab), 1e-12
    )
    closest = a[None] + np.clip(t, 0, 1)[..., None] * ab[None]
    return np.linalg.norm(points[:, None, :] - closest, axis=2).min(axis=1)
