"""Monocular two-view initialisation: model selection, motion, scale."""

from pathlib import Path

import cv2
import numpy as np

from aeroinspect.datasets.detect import open_dataset
from aeroinspect.datasets.synthetic import inspection_scene
from aeroinspect.enhance import to_grey
from aeroinspect.features import ORBExtractor, descriptor_matches, rotation_consistent
from aeroinspect.slam.initializer import initialise


def matched(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    extractor = ORBExtractor()
    fa, fb = extractor.extract(a), extractor.extract(b)
    pairs, _ = descriptor_matches(fa.descriptors, fb.descriptors, ratio=0.9)
    pairs = pairs[rotation_consistent(fa.angle[pairs[:, 0]], fb.angle[pairs[:, 1]])]
    return fa.xy[pairs[:, 0]].astype(np.float64), fb.xy[pairs[:, 1]].astype(np.float64)


def rotation_error_deg(R: np.ndarray, R_true: np.ndarray) -> float:
    return float(np.degrees(np.linalg.norm(cv2.Rodrigues(R @ R_true.T)[0])))


def test_tum_pair_recovers_the_ground_truth_motion(shared_data: Path) -> None:
    seq = open_dataset(shared_data / "tum_rgbd_snippets/fr2_desk_10hz_20f")
    cam, gt = seq.rig.left, seq.groundtruth
    a, b = seq.frame(0), seq.frame(5)

    def undistort(xy: np.ndarray) -> np.ndarray:
        return cv2.undistortPoints(xy.reshape(-1, 1, 2), cam.K, cam.D, P=cam.K).reshape(-1, 2)

    p1, p2 = matched(to_grey(a.image), to_grey(b.image))
    init = initialise(undistort(p1), undistort(p2), cam.K)
    assert init is not None and init.model == "F"
    poses = gt.matrices()
    Ta = poses[np.argmin(np.abs(gt.timestamps - a.timestamp))]
    Tb = poses[np.argmin(np.abs(gt.timestamps - b.timestamp))]
    T21 = np.linalg.inv(Tb) @ Ta
    cos = init.t @ T21[:3, 3] / (np.linalg.norm(init.t) * np.linalg.norm(T21[:3, 3]))
    assert cos > 0.95
    assert rotation_error_deg(init.R, T21[:3, :3]) < 1.5
    assert abs(np.median(init.points[:, 2]) - 1.0) < 1e-9  # scale: median depth 1
    assert len(init.points) >= 50


def test_a_plane_selects_the_homography() -> None:
    plane = inspection_scene(480, 752, seed=8)
    K = np.array([[500.0, 0, 376.0], [0, 500.0, 240.0], [0, 0, 1.0]])
    R, _ = cv2.Rodrigues(np.array([0.0, 0.08, 0.02]))
    t = np.array([0.25, 0.02, 0.0])  # plane at depth 2: H = K (R + t nᵀ / d) K⁻¹
    n = np.array([0.0, 0.0, 1.0])
    H = K @ (R + np.outer(t, n) / 2.0) @ np.linalg.inv(K)
    moved = cv2.warpPerspective(plane, H, (752, 480))
    p1, p2 = matched(plane, moved)
    inside = (p1[:, 0] > 60) & (p1[:, 0] < 690)
    init = initialise(p1[inside], p2[inside], K)
    assert init is not None and init.model == "H" and init.ratio_h > 0.45
    assert rotation_error_deg(init.R, R) < 1.0
    assert init.t @ t / (np.linalg.norm(init.t) * np.linalg.norm(t)) > 0.98


def test_no_motion_is_refused() -> None:
    image = inspection_scene(240, 320, seed=2)
    p1, p2 = matched(image, image)
    K = np.array([[300.0, 0, 160.0], [0, 300.0, 120.0], [0, 0, 1.0]])
    assert initialise(p1, p2 + np.random.default_rng(0).normal(0, 0.3, p2.shape), K) is None
