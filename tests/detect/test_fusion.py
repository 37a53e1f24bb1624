"""Detections placed with a covariance and fused into defects across frames."""

import numpy as np
from scipy.spatial.transform import Rotation

from aeroinspect.detect.localise import (
    GATE_99,
    POSE_SIGMA,
    DefectMap,
    Detection,
    localise,
    merge,
    place,
)
from aeroinspect.features.frame import StereoFrame
from aeroinspect.features.orb import Features

K = np.array([[376.0, 0, 375.5], [0, 376.0, 239.5], [0, 0, 1]])


def frame_with_points(xy: np.ndarray, depth: np.ndarray) -> StereoFrame:
    n = len(xy)
    zeros = np.zeros(n, np.float32)
    feats = Features(
        xy.astype(np.float32), np.zeros(n, np.int32), np.ones(n, np.float32), zeros, zeros,
        np.zeros((n, 32), np.uint8), np.zeros(n, bool), (20, 7), 0,
    )  # fmt: skip
    pts = np.column_stack(
        [(xy[:, 0] - K[0, 2]) / K[0, 0] * depth, (xy[:, 1] - K[1, 2]) / K[1, 1] * depth, depth]
    )
    return StereoFrame(0, 0.0, feats, pts)


def test_localise_back_projects_the_box_centre_at_the_stereo_depth() -> None:
    rng = np.random.default_rng(0)
    xy = np.column_stack([rng.uniform(300, 450, 40), rng.uniform(200, 280, 40)])
    frame = frame_with_points(xy, np.full(40, 1.5))
    T_wc = np.eye(4)
    T_wc[:3, 3] = [1.0, 2.0, 3.0]
    pos, width = localise((300, 200, 452, 280), frame, K, T_wc)
    expected = np.array([(376 - 375.5) / 376 * 1.5, (240 - 239.5) / 376 * 1.5, 1.5])
    expected += np.array([1.0, 2.0, 3.0])
    assert np.allclose(pos, expected, atol=1e-9) and abs(width - 152 / 376 * 1.5) < 1e-9
    assert localise((0, 0, 50, 50), frame, K, T_wc) == (None, None)  # no depth inside
    assert localise((300, 200, 452, 280), frame, K, None) == (None, None)  # no pose


def test_a_placed_box_is_uncertain_along_the_ray_by_the_stereo_depth_error() -> None:
    rng = np.random.default_rng(1)
    xy = np.column_stack([rng.uniform(300, 450, 60), rng.uniform(200, 280, 60)])
    frame = frame_with_points(xy, np.full(60, 2.0))
    T_wc = np.eye(4)
    T_wc[:3, :3] = Rotation.from_euler("y", 90, degrees=True).as_matrix()  # looking along +x
    at = place((300, 200, 452, 280), frame, K, T_wc, baseline=0.05)
    assert abs(at.width_m - 152 / 376 * 2.0) < 1e-9 and abs(at.height_m - 80 / 376 * 2.0) < 1e-9
    sx, sy, sz = np.sqrt(np.diag(at.covariance))
    # along the ray (world x): z² σ_d / (f b) = 4 · 0.5 / 18.8 = 0.106 m, and the pose's
    assert abs(sx - np.hypot(4 * 0.5 / (376 * 0.05), POSE_SIGMA)) < 1e-3
    # across it (camera y is world y, camera x world −z): a tenth of the box, and the pose
    assert abs(sy - np.hypot(0.1 * at.height_m, POSE_SIGMA)) < 1e-3
    assert abs(sz - np.hypot(0.1 * at.width_m, POSE_SIGMA)) < 1e-3
    assert place((300, 200, 452, 280), frame, K, None) is None


def test_off_the_axis_the_depth_error_lies_along_the_ray() -> None:
    rng = np.random.default_rng(2)
    xy = np.column_stack([rng.uniform(660, 740, 40), rng.uniform(200, 280, 40)])
    frame = frame_with_points(xy, np.full(40, 2.0))
    at = place((660, 200, 740, 280), frame, K, np.eye(4), baseline=0.05)
    _, vectors = np.linalg.eigh(at.covariance)
    ray = at.position / np.linalg.norm(at.position)
    # the largest error lies along the ray (within 5°: the box's own error tilts it a little)
    assert abs(vectors[:, -1] @ ray) > np.cos(np.radians(5))
    assert np.degrees(np.arccos(ray[2])) > 35  # 41° off the optical axis


def test_a_patch_seen_at_a_slant_is_placed_at_its_centre_and_keeps_its_size() -> None:
    """A 20 cm square patch on a plane tilted 65° from square to the camera (a ceiling
    patch seen from below, 1.8 m off), its keypoints' depths with 1 % noise and a tenth of
    them wrong: the footprint on the fitted plane puts its centre within 1.5 cm of the truth
    and its sides within 10 %; the median depth square to the axis, as before, shrank its
    height to about a quarter (5.5 cm): the height of a patch then depends on where it is
    seen from, and a re-inspection from elsewhere calls it grown."""
    rng = np.random.default_rng(4)
    tilt = np.radians(65)
    centre = np.array([0.1, -0.3, 1.8])
    u = np.array([1.0, 0.0, 0.0])  # the patch's axes: across the image, and up the slant
    v = np.array([0.0, -np.cos(tilt), np.sin(tilt)])
    corners = [centre + a * 0.1 * u + b * 0.1 * v for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    pix = np.array([K @ c / c[2] for c in corners])[:, :2]
    box = (*pix.min(axis=0), *pix.max(axis=0))
    on = rng.uniform(-0.1, 0.1, (150, 2))
    world = centre + on[:, :1] * u + on[:, 1:] * v
    xy = (world @ K.T)[:, :2] / world[:, 2:]
    depth = world[:, 2] * (1 + rng.normal(0, 0.01, len(world)))
    wrong = rng.random(len(world)) < 0.1
    depth[wrong] = rng.uniform(1.0, 3.0, wrong.sum())
    frame = frame_with_points(xy, depth)
    at = place(box, frame, K, np.eye(4), baseline=0.05)
    assert np.linalg.norm(at.position - centre) < 0.015, at.position - centre
    assert abs(at.width_m - 0.2) < 0.02 and abs(at.height_m - 0.2) < 0.02, (at.width_m, at.height_m)
    square = place(box, frame, K, np.eye(4), baseline=0.05, min_plane_points=10**6)
    assert square.height_m < 0.1
    # a fronto-parallel patch: the same place either way
    flat = frame_with_points(xy, np.full(len(xy), 1.8))
    a, b = place(box, flat, K, np.eye(4)), place(box, flat, K, np.eye(4), min_plane_points=10**6)
    assert np.allclose(a.position, b.position) and abs(a.width_m - b.width_m) < 1e-9


def tilted_wall(rng, n: int, box, margin: float, depth_noise: float = 0.005):
    """Keypoints on the wall z = 1.5 + 0.4 x (camera frame) in the box grown by
    ``margin`` of its size, none in the box itself, with ``depth_noise`` relative."""
    x1, y1, x2, y2 = box
    w, h = x2 - x1, y2 - y1
    xy = np.column_stack([rng.uniform(x1 - margin * w, x2 + margin * w, 4 * n),
                          rng.uniform(y1 - margin * h, y2 + margin * h, 4 * n)])  # fmt: skip
    outside = ~((xy[:, 0] > x1) & (xy[:, 0] < x2) & (xy[:, 1] > y1) & (xy[:, 1] < y2))
    xy = xy[outside][:n]
    nx = (xy[:, 0] - K[0, 2]) / K[0, 0]
    depth = 1.5 / (1 - 0.4 * nx)  # z = 1.5 + 0.4 x with x = nx z
    return xy, depth * (1 + rng.normal(0, depth_noise, len(xy)))


def test_a_box_without_points_of_its_own_is_placed_on_the_wall_around_it() -> None:
    """A smooth patch (no keypoint inside its box) on a tilted wall with keypoints around
    it: placed on the wall's plane where the box's ray meets it, sized on it, and less sure
    along the ray the fewer and noisier the wall's points; points on one side of it only
    (the centre outside them: extrapolation) place nothing."""
    rng = np.random.default_rng(5)
    box = (340.0, 200.0, 420.0, 260.0)
    xy, depth = tilted_wall(rng, 60, box, 0.5)
    at = place(box, frame_with_points(xy, depth), K, np.eye(4), baseline=0.05)
    assert at is not None and not at.own_points
    ray = np.array([(380 - K[0, 2]) / K[0, 0], (230 - K[1, 2]) / K[1, 1], 1.0])
    true_z = 1.5 / (1 - 0.4 * ray[0])
    assert np.linalg.norm(at.position - ray * true_z) < 0.01, at.position - ray * true_z
    assert abs(at.width_m - 80 / K[0, 0] * true_z * np.hypot(1, 0.4)) < 0.01 * at.width_m + 1e-3
    assert abs(at.height_m - 60 / K[1, 1] * true_z) < 0.01 * at.height_m + 1e-3

    def along_ray(placed) -> float:  # the depth's own variance (m²), without the pose's
        ray = placed.position / np.linalg.norm(placed.position)
        return float(ray @ placed.covariance @ ray) - POSE_SIGMA**2

    frame = frame_with_points(xy, depth)
    xy_n, depth_n = tilted_wall(np.random.default_rng(6), 12, box, 0.5, depth_noise=0.03)
    noisy = place(box, frame_with_points(xy_n, depth_n), K, np.eye(4))
    assert noisy is not None and np.linalg.norm(noisy.position - ray * true_z) < 0.05
    assert along_ray(noisy) > 4 * along_ray(place(box, frame, K, np.eye(4)))
    left = xy[:, 0] < 340
    assert left.sum() >= 8
    assert place(box, frame_with_points(xy[left], depth[left]), K, np.eye(4)) is None
    assert place(box, frame_with_points(xy, depth), K, np.eye(4), surround=1.0) is None


def observation(rng, centre, kind, frame, score=0.6, width=0.12, sigma=0.015) -> Detection:
    """A detection of the patch at ``centre``: its place scattered by ``sigma`` (a box
    centre's error and the pose's) with a covariance as :func:`place` gives one."""
    cov = np.diag([(0.1 * width) ** 2] * 2 + [0.05**2]) + POSE_SIGMA**2 * np.eye(3)
    return Detection(frame, 0.05 * frame, kind, score, (0, 0, 10, 10),
                     centre + rng.normal(0, sigma, 3), width * rng.uniform(0.9, 1.1), cov,
                     width * rng.uniform(0.9, 1.1))  # fmt: skip


def test_ten_detections_of_one_patch_are_one_defect() -> None:
    rng = np.random.default_rng(0)
    centre = np.array([2.0, 1.2, -0.3])
    kinds = ["nubby"] * 7 + ["fastener"] * 3
    dets = [observation(rng, centre, kind, 5 * k) for k, kind in enumerate(kinds)]
    (defect,) = merge(dets)
    assert defect.detections == 10 and defect.kind == "nubby"
    assert np.linalg.norm(defect.position - centre) < 0.02
    assert abs(defect.width_m - 0.12) < 0.015 and abs(defect.height_m - 0.12) < 0.015
    assert defect.frames == [5 * k for k in range(10)]
    assert abs(defect.confidence - (1 - 0.4**10)) < 1e-9
    # fused, its own error shrinks; the pose's, shared by every detection, stays
    pose = 3 * POSE_SIGMA**2
    assert np.trace(defect.covariance) - pose < (np.trace(dets[0].covariance) - pose) / 5
    assert np.linalg.eigvalsh(defect.covariance).min() >= POSE_SIGMA**2 - 1e-12


def test_one_patch_boxed_as_two_classes_in_a_frame_is_one_defect_placed_once() -> None:
    cov = np.eye(3) * 0.04**2
    box = (0, 0, 10, 10)
    fused = DefectMap()
    one = fused.add(Detection(4, 0.2, "bar", 0.7, box, np.zeros(3), 0.1, cov))
    two = fused.add(Detection(4, 0.2, "nubby", 0.4, box, np.full(3, 0.01), 0.1, cov))
    assert one is two and len(fused.defects) == 1 and two.detections == 2
    assert np.allclose(two.position, 0.0) and two.frames == [4]  # placed by the first only
    assert two.votes == {"bar": 0.7, "nubby": 0.4} and two.kind == "bar"
    # confirmed by the frames it is seen in, not by the boxes: the third frame confirms it
    assert not two.confirmed
    fused.add(Detection(9, 0.45, "bar", 0.6, box, np.zeros(3), 0.1, cov))
    assert not two.confirmed
    fused.add(Detection(14, 0.7, "bar", 0.6, box, np.zeros(3), 0.1, cov))
    assert two.confirmed and two.frames == [4, 9, 14]


def test_two_patches_twenty_centimetres_apart_stay_two() -> None:
    rng = np.random.default_rng(3)
    a, b = np.array([3.0, 1.2, 0.0]), np.array([3.2, 1.2, 0.0])
    dets = []
    for k in range(10):  # seen together in every frame
        dets += [observation(rng, a, "bar", k, 0.7, 0.1), observation(rng, b, "nubby", k, 0.5, 0.1)]
    defects = merge(dets)
    assert len(defects) == 2
    first, second = defects  # strongest first
    assert first.kind == "bar" and np.linalg.norm(first.position - a) < 0.02
    assert second.kind == "nubby" and np.linalg.norm(second.position - b) < 0.02
    assert first.detections == second.detections == 10


def test_the_gate_is_a_mahalanobis_distance() -> None:
    cov = np.eye(3) * 0.03**2
    fused = DefectMap()
    fused.add(Detection(0, 0.0, "bar", 0.5, (0, 0, 1, 1), np.zeros(3), 0.1, cov))
    # the combined σ is 0.03·√2 a side: inside the 99 % gate at 3.3σ, outside at 3.5σ
    inside = 3.3 * 0.03 * np.sqrt(2) * np.array([1.0, 0, 0])
    outside = 3.5 * 0.03 * np.sqrt(2) * np.array([0, 1.0, 0])
    assert 3.3**2 < GATE_99 < 3.5**2
    fused.add(Detection(1, 0.1, "bar", 0.5, (0, 0, 1, 1), outside, 0.1, cov))
    assert len(fused.defects) == 2
    joined = fused.add(Detection(2, 0.2, "bar", 0.5, (0, 0, 1, 1), inside, 0.1, cov))
    assert joined is fused.defects[0] and joined.detections == 2
    assert fused.add(Detection(3, 0.3, "bar", 0.5, (0, 0, 1, 1), None, None)) is None
