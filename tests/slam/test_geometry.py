"""Pose helpers and the robust pose-only optimisation."""

import numpy as np

from aeroinspect.slam.geometry import from_rvec, invert, project, refine_pose, to_rvec

K = np.array([[376.0, 0, 376.0], [0, 376.0, 240.0], [0, 0, 1.0]])


def pose(rng: np.random.Generator) -> np.ndarray:
    return from_rvec(rng.normal(0, 0.2, 3), rng.normal(0, 0.3, 3))


def test_invert_and_rvec_round_trip(rng: np.random.Generator) -> None:
    T = pose(rng)
    np.testing.assert_allclose(invert(T) @ T, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(from_rvec(*to_rvec(T)), T, atol=1e-12)


def test_refine_recovers_the_pose_despite_outliers(rng: np.random.Generator) -> None:
    T = pose(rng)
    points = (
        np.column_stack(
            [rng.uniform(-2, 2, 300), rng.uniform(-1.5, 1.5, 300), rng.uniform(2, 6, 300)]
        )
        @ invert(T)[:3, :3].T
        + invert(T)[:3, 3]
    )
    uv, z = project(T, points, K)
    assert (z > 0).all()
    noisy = uv + rng.normal(0, 0.5, uv.shape)
    noisy[:40] += rng.uniform(20, 60, (40, 2))  # gross outliers
    start = T @ from_rvec(np.array([0.02, -0.01, 0.015]), np.array([0.05, 0.03, -0.04]))
    refined, inlier = refine_pose(start, points, noisy, np.ones(300), K)
    assert np.abs(refined[:3, 3] - T[:3, 3]).max() < 0.01
    assert not inlier[:40].any() and inlier[40:].mean() > 0.9
