"""Absolute pose with a known vertical (relocalisation with an IMU's gravity)."""

import numpy as np
from scipy.spatial.transform import Rotation

from aeroinspect.slam.upright import align, upright_ransac

K = np.array([[376.0, 0.0, 376.0], [0.0, 376.0, 240.0], [0.0, 0.0, 1.0]])


def test_align_takes_one_direction_onto_another() -> None:
    rng = np.random.default_rng(0)
    for a, b in [*rng.normal(size=(10, 2, 3)), ([0, 0, 1.0], [0, 0, -1.0])]:
        R = align(np.asarray(a), np.asarray(b))
        assert np.allclose(R @ R.T, np.eye(3)) and np.isclose(np.linalg.det(R), 1.0)
        assert np.allclose(R @ a / np.linalg.norm(a), b / np.linalg.norm(b))


def test_the_pose_is_found_among_four_fifths_of_wrong_matches() -> None:
    """A camera rolled, pitched and turned, 200 stereo matches of which 160 are wrong
    (their map points elsewhere), stereo points 5 mm noisy: RANSAC over pairs with the
    camera's gravity gives the pose within 3 cm and 1° (a hypothesis from two points; the
    tracker's pose optimisation refines it) and the 40 right matches as its inliers;
    EPnP-RANSAC with the same 300 iterations rarely would (0.2⁵: 0.03 % of its samples
    are all right)."""
    rng = np.random.default_rng(1)
    R_wc = Rotation.from_euler("xyz", [-95.0, 4.0, 30.0], degrees=True).as_matrix()
    c = np.array([1.0, 0.2, -0.3])
    X_c = np.column_stack([rng.uniform(-1, 1, 200), rng.uniform(-0.6, 0.6, 200),
                           rng.uniform(1, 3, 200)])  # fmt: skip
    xy = X_c[:, :2] / X_c[:, 2:] * K[0, 0] + K[:2, 2]
    P_w = X_c @ R_wc.T + c
    wrong = np.arange(40, 200)
    P_w[wrong] = P_w[rng.permutation(wrong)] + rng.normal(0, 0.3, (160, 3))
    X_noisy = X_c + rng.normal(0, 0.005, X_c.shape)  # stereo depth is noisier than pixels
    X_noisy[::7, 2] = np.nan  # some keypoints without a stereo match
    up_w = np.array([0.0, 0.0, 1.0])
    down_c = R_wc.T @ -up_w
    T_cw, inliers = upright_ransac(P_w, X_noisy, xy, K, up_w, down_c, iterations=300)
    assert np.linalg.norm(-T_cw[:3, :3].T @ T_cw[:3, 3] - c) < 0.03
    assert np.degrees(Rotation.from_matrix(T_cw[:3, :3] @ R_wc).magnitude()) < 1.0
    assert inliers[:40].sum() >= 36 and inliers[40:].sum() <= 2


def test_fewer_than_two_stereo_points_give_no_pose() -> None:
    X = np.full((5, 3), np.nan)
    X[0] = (0.0, 0.0, 2.0)
    got = upright_ransac(np.zeros((5, 3)), X, np.zeros((5, 2)), K, np.array([0, 0, 1.0]),
                         np.array([0, 1.0, 0]))  # fmt: skip
    assert got is None
