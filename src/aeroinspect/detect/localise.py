"""Detections placed in the world and merged into defects: a box's centre at the stereo
depth of the keypoints inside it, posed by the odometry; nearby detections merged, the
class by majority vote. Shared by the simulated inspection and the onboard runtime."""

from dataclasses import dataclass, field

import numpy as np

from aeroinspect.features.frame import StereoFrame


@dataclass
class Detection:
    frame: int
    time: float
    kind: str
    score: float
    box: tuple[float, float, float, float]
    position: np.ndarray | None  # world (m), from stereo depth and the VO pose
    width_m: float | None


def localise(
    box: tuple[float, float, float, float],
    stereo: StereoFrame,
    K: np.ndarray,
    T_wc: np.ndarray | None,
    min_points: int = 3,
) -> tuple[np.ndarray | None, float | None]:
    """World position of a box's centre at the median stereo depth of the keypoints inside
    the box's middle 80 %, and its width in metres; None without a pose or enough depth."""
    if T_wc is None:
        return None, None
    x1, y1, x2, y2 = box
    mx, my = 0.1 * (x2 - x1), 0.1 * (y2 - y1)
    xy = stereo.features.xy
    inside = (
        stereo.has_depth
        & (xy[:, 0] >= x1 + mx) & (xy[:, 0] <= x2 - mx)
        & (xy[:, 1] >= y1 + my) & (xy[:, 1] <= y2 - my)
    )  # fmt: skip
    if inside.sum() < min_points:
        return None, None
    z = float(np.median(stereo.points_c[inside, 2]))
    u, v = (x1 + x2) / 2, (y1 + y2) / 2
    p_c = np.array([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z])
    return T_wc[:3, :3] @ p_c + T_wc[:3, 3], (x2 - x1) / K[0, 0] * z


@dataclass
class Defect:
    kind: str
    position: np.ndarray
    width_m: float
    score: float
    detections: int
    best_frame: int
    best_box: tuple[float, float, float, float]
    votes: dict[str, int] = field(default_factory=dict)


def merge(detections: list[Detection], radius: float = 0.3) -> list[Defect]:
    """Greedy, strongest first: a localised detection joins the nearest defect within
    ``radius`` (its position becomes the running mean), or starts a new one; the class is
    the majority vote."""
    defects: list[Defect] = []
    for d in sorted((d for d in detections if d.position is not None), key=lambda d: -d.score):
        near = [(np.linalg.norm(f.position - d.position), f) for f in defects]
        near = [(dist, f) for dist, f in near if dist < radius]
        if near:
            _, f = min(near, key=lambda x: x[0])
            n = f.detections
            f.position = (f.position * n + d.position) / (n + 1)
            f.width_m = (f.width_m * n + (d.width_m or 0.0)) / (n + 1)
            f.detections += 1
            f.votes[d.kind] = f.votes.get(d.kind, 0) + 1
            f.kind = max(f.votes, key=f.votes.get)
        else:
            defects.append(
                Defect(
                    d.kind,
                    d.position.copy(),
                    d.width_m or 0.0,
                    d.score,
                    1,
                    d.frame,
                    d.box,
                    {d.kind: 1},
                )
            )
    return defects
