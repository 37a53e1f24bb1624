"""Absolute pose with a known vertical (relocalisation with an IMU's gravity)."""

import numpy as np
from scipy.spatial.transform import Rotation

from aeroinspect.slam.upright import align, upright_ransac, upright_vote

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


def _repeating_wall(rng: np.random.Generator, n: int = 400):
    """A camera turned 70° about the vertical and pitched 8°, seeing ``n`` points of a wall
    1–3 m away; the world's up is +z."""
    R_wc = Rotation.from_euler("zx", [70.0, -98.0], degrees=True).as_matrix()
    c = np.array([2.0, -0.5, 0.3])
    X_c = np.column_stack([rng.uniform(-1, 1, n), rng.uniform(-0.6, 0.6, n),
                           rng.uniform(1, 3, n)])  # fmt: skip
    return R_wc, c, X_c, X_c @ R_wc.T + c


def test_the_vote_finds_the_pose_and_its_look_alike_among_mostly_wrong_matches() -> None:
    """Each of 400 stereo keypoints matched to its 5 nearest map points by descriptor, as
    in a texture that repeats: the right point is among them for a fifth of the
    keypoints (80 of 2000 matches, 4 %), the same texture one period (1.7 m) along the
    shell for a tenth (40), and the rest anywhere. The strongest peak is the pose, within
    5 cm and 2°, its voters the right matches; the look-alike a period away is a peak of
    its own, so that a ratio test on whole poses sees it; no two peaks are the same
    pose."""
    rng = np.random.default_rng(3)
    R_wc, c, X_c, P_right = _repeating_wall(rng)
    k, shift = 5, np.array([1.7, 0.0, 0.0])
    keypoint = np.repeat(np.arange(len(X_c)), k)
    P_w = rng.uniform([-1, -2, -1], [6, 2, 2], (len(keypoint), 3))  # anywhere
    slot = rng.permutation(len(X_c))[:120] * k + rng.integers(0, k, 120)
    right, alike = slot[:80], slot[80:]
    P_w[right] = P_right[keypoint[right]]
    P_w[alike] = P_right[keypoint[alike]] + shift
    X_noisy = X_c[keypoint] + rng.normal(0, 0.005, (len(keypoint), 3))
    up_w = np.array([0.0, 0.0, 1.0])
    peaks = upright_vote(P_w, X_noisy, keypoint, up_w, R_wc.T @ -up_w)
    best = peaks[0]
    assert np.linalg.norm(best.centre - c) < 0.05
    assert np.degrees(Rotation.from_matrix(best.R_wc.T @ R_wc).magnitude()) < 2.0
    assert np.isin(best.members, right).mean() > 0.8 and best.votes >= 60
    assert any(np.linalg.norm(p.centre - c - shift) < 0.05 for p in peaks[1:])
    assert all(p.votes < best.votes for p in peaks[1:])
    for i, a in enumerate(peaks):
        for b in peaks[i + 1 :]:
            turn = np.degrees(Rotation.from_matrix(a.R_wc.T @ b.R_wc).magnitude())
            assert np.linalg.norm(a.centre - b.centre) > 0.25 or turn > 9.0


def test_no_peak_stands_out_from_matches_that_are_all_wrong() -> None:
    rng = np.random.default_rng(4)
    R_wc, _, X_c, _ = _repeating_wall(rng, 300)
    P_w = rng.uniform([-1, -2, -1], [6, 2, 2], (300, 3))
    up_w = np.array([0.0, 0.0, 1.0])
    peaks = upright_vote(P_w, X_c, np.arange(300), up_w, R_wc.T @ -up_w, min_votes=10)
    assert peaks == []
    assert upright_vote(P_w[:3], X_c[:3], np.arange(3), up_w, R_wc.T @ -up_w) == []
