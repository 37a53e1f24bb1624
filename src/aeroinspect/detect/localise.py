"""Detections placed in the world and fused into defects. A detection's place is the centre of
its box's footprint on the surface: the plane through the stereo points of the keypoints
inside the box (fitted as inverse depth, linear in the image's normalised coordinates for
any plane, with a robust refit), on which the rays of the box's corners land; where that
plane is not well fixed (few points, points spread over less than a tenth of the box along
either axis (std), or corners that would lie at under half or over twice the points' median
depth), the plane square to the axis at that median depth. A box with too few stereo points
of its own (a corroded patch is often too smooth for keypoints) is placed on the surface
around it: the plane through the points in the box grown to twice its size, when they lie on
every side of its centre, its depth error that of the plane where the box's ray meets it
(from the fit's covariance). The footprint gives the physical width and height (its edges'
mean lengths), so a patch seen at a slant is neither placed short of its centre nor shrunk.
The place is posed by the odometry, with a covariance: across the ray, a tenth of the box's
size (how far a detector's box centre strays); along the ray (a depth error δz moves the
point by δz · (x/z, y/z, 1)), the spread of the points' depths about the plane and the
stereo depth error z² σ_d / (f b) (a disparity error σ_d of half a pixel); and on every axis
``POSE_SIGMA``, the odometry's drift while a patch is in view (the default mission's RMS ATE
is 0.7–4.4 cm), which every detection of a patch shares. Fusion (:class:`DefectMap`) is
online, one detection at a time in flight order, as a tracker fuses measurements: a
detection joins the defect whose estimate it fits best by Mahalanobis distance within the χ²
gate (3 degrees of freedom, 99 %), whose position then fuses it by inverse-covariance
weighting of the detections' own errors, the pose's part added once; otherwise it starts a
defect. Each defect keeps its physical size (the median of its detections'), its class by
score-weighted vote and a confidence (noisy-OR of its best score in each frame), and is
*confirmed* once seen in ``CONFIRM_FRAMES`` frames (as a multi-target tracker confirms a new
track after repeated hits, and ORB-SLAM culls a new map point that fewer than three
keyframes observe): a box in one or two frames is most often the background, and the report
lists it apart, as a candidate to look at again. Shared by the simulated inspection, the
onboard runtime and the report; poses and depths come in as arrays."""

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
    covariance: np.ndarray | None = None  # 3×3 world (m²); None: assumed_covariance(width)
    height_m: float | None = None


POSE_SIGMA = 0.03  # m: the least error a detection's place has (the odometry's drift)


@dataclass(frozen=True)
class Placed:
    """Where a box lies in the world: its centre (m), covariance (3×3, m²), physical width
    and height (m), depth (m) along the camera's axis, and whether the stereo points were
    the box's own or those of the surface around it."""

    position: np.ndarray
    covariance: np.ndarray
    width_m: float
    height_m: float
    depth: float
    own_points: bool = True  # False: placed on the surface around the box (no points inside)


def place(
    box: tuple[float, float, float, float],
    stereo: StereoFrame,
    K: np.ndarray,
    T_wc: np.ndarray | None,
    baseline: float | None = None,
    min_points: int = 3,
    disparity_sigma: float = 0.5,
    min_plane_points: int = 8,
    surround: float = 2.0,
) -> Placed | None:
    """The centre of the box's footprint on the surface seen through its middle 80 % (see
    the module's docstring), posed by ``T_wc``, with its covariance (without a
    ``baseline`` only the depths' spread counts along the ray). A slanted plane needs
    ``min_plane_points``. With fewer than ``min_points`` depths in the box (a corroded
    patch is often too smooth for keypoints of its own), the surface around it: the plane
    through the depths in the box grown to ``surround`` times its size, when they surround
    its centre (on each side of it, across and along), the depth's error along the ray
    then that of the plane where the ray meets it (its least-squares covariance). None
    without a pose or either."""
    if T_wc is None:
        return None
    x1, y1, x2, y2 = box
    xy = stereo.features.xy
    depth = stereo.has_depth
    fx, fy = K[0, 0], K[1, 1]
    rays = np.array([[(u - K[0, 2]) / fx, (v - K[1, 2]) / fy, 1.0]
                     for u, v in ((x1, y1), (x2, y1), (x2, y2), (x1, y2))])  # fmt: skip
    inside = depth & _within(xy, box, -0.1)
    if inside.sum() >= min_points:
        points = stereo.points_c[inside]
        # a plane fixed by points bunched in a corner of the box is extrapolated to its corners
        spans = np.std(xy[inside], axis=0) >= 0.1 * np.array([x2 - x1, y2 - y1])
        fitted = _surface(points, min_plane_points) if spans.all() else None
        median = float(np.median(points[:, 2]))
        plane = fitted[0] if fitted is not None else None
        if plane is None or not _plausible(rays @ plane, median):
            plane = np.array([0.0, 0.0, 1.0 / median])  # square to the axis at the median depth
            residuals = points[:, 2] - median
        else:
            residuals = fitted[1]
        spread = 1.4826 * float(np.median(np.abs(residuals))) / np.sqrt(len(points))
        plane_cov = None
    else:
        around = depth & _within(xy, box, (surround - 1) / 2)
        offsets = xy[around] - np.array([(x1 + x2) / 2, (y1 + y2) / 2])
        sides = np.concatenate([(offsets < 0).sum(axis=0), (offsets > 0).sum(axis=0)])
        if sides.min() < 2:  # the box's centre is not among them: nothing to interpolate
            return None
        points = stereo.points_c[around]
        fitted = _surface(points, min_plane_points)
        if fitted is None or not _plausible(rays @ fitted[0], float(np.median(points[:, 2]))):
            return None
        plane, _, plane_cov = fitted
        spread = 0.0
    inverse = rays @ plane
    corners = rays / inverse[:, None]  # the box's corners on the plane, camera frame
    p_c = corners.mean(axis=0)
    edges = np.linalg.norm(corners - np.roll(corners, -1, axis=0), axis=1)  # top right bottom left
    width, height = float(edges[0] + edges[2]) / 2, float(edges[1] + edges[3]) / 2
    z = float(p_c[2])
    if plane_cov is not None:  # z = 1 / (r · plane): δz = z² r · δplane, r the centre's ray
        r = p_c / z
        spread = z * z * float(np.sqrt(r @ plane_cov @ r))
    stereo_sigma = z * z * disparity_sigma / (fx * baseline) if baseline else 0.0
    # in the camera's axes: the box centre's error across, and the depth's along the ray
    # (a depth error δz moves the point by δz · (x/z, y/z, 1)), then the pose's
    ray = p_c / z
    cov_c = np.diag([(0.1 * width) ** 2, (0.1 * height) ** 2, 0.0])
    cov_c += (spread**2 + stereo_sigma**2) * np.outer(ray, ray)
    R = T_wc[:3, :3]
    cov = R @ cov_c @ R.T + POSE_SIGMA**2 * np.eye(3)
    return Placed(R @ p_c + T_wc[:3, 3], cov, width, height, z, plane_cov is None)


def _within(xy: np.ndarray, box: tuple[float, float, float, float], grow: float) -> np.ndarray:
    """``(N,) bool``: the points in the box grown by ``grow`` of its size on each side
    (−0.1: its middle 80 %)."""
    x1, y1, x2, y2 = box
    mx, my = grow * (x2 - x1), grow * (y2 - y1)
    return (
        (xy[:, 0] >= x1 - mx) & (xy[:, 0] <= x2 + mx)
        & (xy[:, 1] >= y1 - my) & (xy[:, 1] <= y2 + my)
    )  # fmt: skip


def _plausible(inverse: np.ndarray, median: float) -> bool:
    """Whether a plane puts the box's corners (their inverse depths) within half and twice
    the points' median depth: a plane fitted through noise can tilt them behind the camera."""
    return bool(np.all((inverse > 0.5 / median) & (inverse < 2.0 / median)))


def _surface(
    points: np.ndarray, min_points: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """The plane through camera-frame ``points`` as ``(a, b, c)`` with 1/z = a x/z + b y/z +
    c (a plane's inverse depth is linear in the normalised image coordinates): least
    squares, then again without the points more than 3 robust sigmas off; the depth
    residuals of the points kept, and the plane's covariance (σ² (AᵀA)⁻¹, σ the robust
    spread of the inverse depths about it). None with fewer than ``min_points`` points."""
    if len(points) < min_points:
        return None
    A = np.column_stack([points[:, 0] / points[:, 2], points[:, 1] / points[:, 2],
                         np.ones(len(points))])  # fmt: skip
    w = 1.0 / points[:, 2]
    keep = np.ones(len(points), bool)
    for _ in range(2):
        plane, *_ = np.linalg.lstsq(A[keep], w[keep], rcond=None)
        off = np.abs(A @ plane - w)
        sigma = 1.4826 * float(np.median(off[keep])) + 1e-9
        keep = off <= 3 * sigma
        if keep.sum() < min_points:
            return None
    z_plane = 1.0 / np.maximum(A[keep] @ plane, 1e-9)
    rest = 1.4826 * float(np.median(np.abs(A[keep] @ plane - w[keep])))
    cov = rest**2 * np.linalg.pinv(A[keep].T @ A[keep])
    return plane, points[keep, 2] - z_plane, cov


def localise(
    box: tuple[float, float, float, float],
    stereo: StereoFrame,
    K: np.ndarray,
    T_wc: np.ndarray | None,
    min_points: int = 3,
) -> tuple[np.ndarray | None, float | None]:
    """World position of a box's centre and its width in metres (:func:`place`); None
    without a pose or enough depth."""
    found = place(box, stereo, K, T_wc, min_points=min_points)
    return (None, None) if found is None else (found.position, found.width_m)


GATE_99 = 11.345  # χ² with 3 degrees of freedom, 99 %
CONFIRM_FRAMES = 3  # frames a defect is seen in before it is confirmed


@dataclass
class Defect:
    """One defect fused from detections: class (by score-weighted vote), world position
    and covariance, physical width and height (m, medians), ``score`` the best detection's,
    ``confidence`` the noisy-OR of the best score in each frame, the frames it was seen
    in, its best detection's frame and box, and whether it is confirmed (seen in enough
    frames)."""

    kind: str
    position: np.ndarray
    width_m: float
    score: float
    detections: int
    best_frame: int
    best_box: tuple[float, float, float, float]
    votes: dict[str, float] = field(default_factory=dict)
    covariance: np.ndarray = field(default_factory=lambda: np.eye(3))
    height_m: float = 0.0
    confidence: float = 0.0
    frames: list[int] = field(default_factory=list)
    confirmed: bool = False
    _information: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)), repr=False)
    _information_x: np.ndarray = field(default_factory=lambda: np.zeros(3), repr=False)
    _widths: list[float] = field(default_factory=list, repr=False)
    _heights: list[float] = field(default_factory=list, repr=False)
    _frame_scores: dict[int, float] = field(default_factory=dict, repr=False)


def assumed_covariance(width_m: float | None) -> np.ndarray:
    """The covariance given a detection placed without one (a recording made before they
    were recorded): isotropic, a tenth of its width, and the pose's ``POSE_SIGMA``."""
    return np.eye(3) * ((0.1 * (width_m or 0.0)) ** 2 + POSE_SIGMA**2)


def _measurement_information(cov: np.ndarray) -> np.ndarray:
    """The information of a detection's own error: its covariance without the pose's
    part, which every detection of a defect shares and which fusing them cannot shrink
    (at least a millimetre a side, so that it inverts)."""
    own = cov - POSE_SIGMA**2 * np.eye(3)
    values, vectors = np.linalg.eigh((own + own.T) / 2)
    return (vectors / np.maximum(values, 1e-6)) @ vectors.T


class DefectMap:
    """Defects fused online from localised detections (see the module's docstring). A
    defect's covariance is that of its fused measurements plus the pose's ``POSE_SIGMA``
    (correlated across them, never averaged away); a second detection of one defect in
    the same frame (the same patch boxed as two classes: NMS runs per class) adds its
    class vote, not its place. A defect is confirmed once seen in ``confirm_frames``
    frames."""

    def __init__(self, gate: float = GATE_99, confirm_frames: int = CONFIRM_FRAMES) -> None:
        self.gate, self.confirm_frames = gate, confirm_frames
        self.defects: list[Defect] = []

    def add(self, d: Detection) -> Defect | None:
        """Fuse one detection (ignored unless localised); the defect it joined or started."""
        if d.position is None:
            return None
        x = np.asarray(d.position, float)
        cov = d.covariance if d.covariance is not None else assumed_covariance(d.width_m)
        best, best_m2 = None, self.gate
        for f in self.defects:
            e = x - f.position
            m2 = float(e @ np.linalg.solve(f.covariance + cov, e))
            if m2 < best_m2:
                best, best_m2 = f, m2
        if best is None:
            best = Defect(d.kind, x.copy(), 0.0, d.score, 0, d.frame, d.box)
            self.defects.append(best)
        if d.frame not in best._frame_scores:
            info = _measurement_information(cov)
            best._information = best._information + info
            best._information_x = best._information_x + info @ x
            fused = np.linalg.inv(best._information)
            best.position = fused @ best._information_x
            best.covariance = fused + POSE_SIGMA**2 * np.eye(3)
            if d.width_m:
                best._widths.append(d.width_m)
                best.width_m = float(np.median(best._widths))
            if d.height_m:
                best._heights.append(d.height_m)
                best.height_m = float(np.median(best._heights))
        best.detections += 1
        best.votes[d.kind] = best.votes.get(d.kind, 0.0) + d.score
        best.kind = max(best.votes, key=best.votes.get)
        if d.score > best._frame_scores.get(d.frame, -1.0):
            best._frame_scores[d.frame] = d.score
        best.frames = sorted(best._frame_scores)
        best.confirmed = len(best.frames) >= self.confirm_frames
        best.confidence = float(1.0 - np.prod([1.0 - s for s in best._frame_scores.values()]))
        if d.score > best.score or best.detections == 1:
            best.score, best.best_frame, best.best_box = d.score, d.frame, d.box
        return best


def merge(detections: list[Detection], confirm_frames: int = CONFIRM_FRAMES) -> list[Defect]:
    """The defects of a flight's detections, fused in flight order (:class:`DefectMap`),
    confirmed or not; strongest first."""
    fused = DefectMap(confirm_frames=confirm_frames)
    for d in sorted(detections, key=lambda d: (d.time, d.frame)):
        fused.add(d)
    return sorted(fused.defects, key=lambda f: -f.score)
