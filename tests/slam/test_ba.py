"""Local bundle adjustment: a perturbed window converges back to the true poses."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aeroinspect.slam.ba import apply, solve, window_problem
from aeroinspect.slam.frame import StereoCamera
from aeroinspect.slam.geometry import invert, project
from aeroinspect.slam.map import KeyFrame, Map


def test_perturbed_keyframes_and_points_are_pulled_back(rng: np.random.Generator) -> None:
    camera = StereoCamera(400.0, 400.0, 320.0, 240.0, 0.1, 640, 480)
    points = rng.uniform([-2, -1.5, 4], [2, 1.5, 8], (80, 3))
    world = Map()
    world.add_points(points, np.zeros((80, 32), np.uint8), 0)
    truth = []
    for k in range(4):
        T_wc = np.eye(4)
        T_wc[0, 3] = 0.3 * k
        truth.append(T_wc)
        uv, z = project(invert(T_wc), points, camera.K)
        u_right = uv[:, 0] - camera.fx * camera.baseline / z
        if k == 3:
            u_right[:] = np.nan  # a monocular keyframe: projection factors
        world.keyframes.append(
            KeyFrame(
                k,
                k,
                0.1 * k,
                T_wc.copy(),
                np.arange(80),
                uv,
                np.ones(80),
                u_right,
                np.zeros((80, 32), np.uint8),
            )
        )
    for kf in world.keyframes[1:]:
        kf.T_wc[:3, 3] += rng.normal(0, 0.03, 3)
    world.positions += rng.normal(0, 0.05, world.positions.shape)
    problem = window_problem(world, camera, window=4, fixed=1)
    assert problem is not None and len(problem.observations) == 320
    solution = solve(problem)
    correction = apply(world, solution, fixed=1)
    for kf, T in zip(world.keyframes, truth, strict=True):
        assert np.allclose(kf.T_wc, T, atol=2e-3)
    assert np.allclose(world.positions, points, atol=1e-2)
    assert correction is not None and solution.error < 1e-3


def test_a_window_without_a_free_keyframe_is_no_problem() -> None:
    world = Map()
    camera = StereoCamera(400.0, 400.0, 320.0, 240.0, 0.1, 640, 480)
    world.keyframes.append(
        KeyFrame(
            0,
            0,
            0.0,
            np.eye(4),
            np.zeros(0, np.int64),
            np.zeros((0, 2)),
            np.zeros(0),
            np.zeros(0),
            np.zeros((0, 32), np.uint8),
        )
    )
    assert window_problem(world, camera, window=5, fixed=1) is None


def test_keyframes_before_the_window_are_held_and_single_views_left_out() -> None:
    """With ``outside``, earlier keyframes join the problem fixed, with their observations
    of the window's points only; a point one keyframe alone sees is left out."""
    camera = StereoCamera(400.0, 400.0, 320.0, 240.0, 0.1, 640, 480)
    world = Map()
    world.add_points(np.tile([0.0, 0.0, 5.0], (6, 1)), np.zeros((6, 32), np.uint8), 0)
    seen = ([0, 1, 5], [0, 1, 2], [1, 2, 3], [2, 3, 4])  # point ids per keyframe, oldest first
    for k, ids in enumerate(seen):
        world.keyframes.append(
            KeyFrame(
                k,
                k,
                0.1 * k,
                np.eye(4),
                np.array(ids),
                np.full((3, 2), 320.0),
                np.ones(3),
                np.full(3, np.nan),
                np.zeros((3, 32), np.uint8),
            )
        )
    plain = window_problem(world, camera, window=2, fixed=1)
    assert plain.fixed == 1 and plain.point_ids.tolist() == [2, 3]  # 1 and 4: one view
    held = window_problem(world, camera, window=2, fixed=1, outside=1)
    assert held.keyframe_ids.tolist() == [1, 2, 3] and held.fixed == 2
    assert held.point_ids.tolist() == [1, 2, 3]  # keyframe 1's point 0 is not the window's
    assert len(held.observations) == 7  # 2 + 3 + 3, less point 4


def _random_window(rng: np.random.Generator) -> tuple[Map, StereoCamera]:
    """Six keyframes along a curve seeing 150 points, stereo and monocular observations
    mixed, 10 % of them gross outliers (so Huber's loss is active), poses and points
    perturbed."""
    camera = StereoCamera(400.0, 400.0, 320.0, 240.0, 0.1, 640, 480)
    points = rng.uniform([-2, -1.5, 3], [2, 1.5, 9], (150, 3))
    world = Map()
    world.add_points(points, np.zeros((150, 32), np.uint8), 0)
    for k in range(6):
        T_wc = np.eye(4)
        T_wc[:3, :3] = Rotation.from_rotvec([0.0, 0.05 * k, 0.02 * k]).as_matrix()
        T_wc[:3, 3] = [0.25 * k, 0.05 * np.sin(k), 0.1 * k]
        seen = np.flatnonzero(rng.random(150) < 0.7)
        uv, z = project(invert(T_wc), points[seen], camera.K)
        uv += rng.normal(0, 0.5, uv.shape)
        bad = rng.random(len(seen)) < 0.1
        uv[bad] += rng.normal(0, 30, (bad.sum(), 2))
        u_right = uv[:, 0] - camera.fx * camera.baseline / z
        u_right[rng.random(len(seen)) < 0.4] = np.nan
        scale = 1.2 ** rng.integers(0, 4, len(seen)).astype(float)
        if k:
            T_wc[:3, 3] += rng.normal(0, 0.02, 3)
        world.keyframes.append(
            KeyFrame(
                k, k, 0.1 * k, T_wc, seen, uv, scale, u_right, np.zeros((len(seen), 32), np.uint8)
            )
        )
    world.positions += rng.normal(0, 0.05, world.positions.shape)
    return world, camera


def test_the_schur_solver_reaches_gtsams_minimum(rng: np.random.Generator) -> None:
    """The compiled Schur-complement solver and GTSAM on one problem (two held keyframes
    before a window of four, one held in it): the same graph error, poses and points."""
    world, camera = _random_window(rng)
    problem = window_problem(world, camera, window=4, iterations=100, fixed=1, outside=2)
    assert problem is not None and problem.fixed == 3
    ours, reference = solve(problem, "schur", 1e-12), solve(problem, "gtsam", 1e-12)
    # GTSAM holds keyframes by a prior of σ 1e-6, ours exactly: its held poses move by
    # ~1e-8 under the outliers' pull, which lowers its error by a few 1e-8 of it
    assert ours.error == pytest.approx(reference.error, rel=1e-7)
    assert np.allclose(ours.poses, reference.poses, atol=1e-6)
    assert np.allclose(ours.points, reference.points, atol=1e-5)
    assert not np.allclose(ours.poses, problem.poses, atol=1e-3)
    assert np.allclose(ours.poses[:3], problem.poses[:3])  # the held ones did not move
    start = solve(replace(problem, iterations=0), "schur")
    assert start.error > 1.5 * ours.error  # it did optimise


def test_the_schur_cost_is_gtsams_graph_error(rng: np.random.Generator) -> None:
    """Before any step, the kernel's cost (Huber's ρ, whitened by the octave σ) equals
    GTSAM's error of the same graph: both optimise one and the same function."""
    world, camera = _random_window(rng)
    problem = window_problem(world, camera, window=6, fixed=1)
    assert solve(replace(problem, iterations=0), "schur").error == pytest.approx(
        solve(replace(problem, iterations=0), "gtsam").error, rel=1e-9
    )
    with pytest.raises(ValueError, match="unknown BA solver"):
        solve(problem, "ceres")


def test_outlier_observations_are_left_out_and_erased(rng: np.random.Generator) -> None:
    """ORB-SLAM's two passes: observations moved 40 px off are flagged after the Huber
    pass, the second pass fits the rest (closer to the truth than Huber alone), and
    ``apply`` erases them from their keyframes; the clean ones stay."""
    camera = StereoCamera(400.0, 400.0, 320.0, 240.0, 0.1, 640, 480)
    points = rng.uniform([-2, -1.5, 4], [2, 1.5, 8], (80, 3))
    world = Map()
    world.add_points(points, np.zeros((80, 32), np.uint8), 0)
    truth, corrupted = [], []
    for k in range(4):
        T_wc = np.eye(4)
        T_wc[0, 3] = 0.3 * k
        truth.append(T_wc)
        uv, _ = project(invert(T_wc), points, camera.K)
        uv += rng.normal(0, 0.3, uv.shape)
        bad = rng.choice(80, 6, replace=False) if k else np.zeros(0, np.int64)
        uv[bad] += 40.0
        corrupted += [(k, int(b)) for b in bad]
        kf = KeyFrame(
            k, k, 0.1 * k, T_wc.copy(), np.arange(80), uv, np.ones(80),
            np.full(80, np.nan), np.zeros((80, 32), np.uint8),
        )  # fmt: skip
        world.keyframes.append(kf)
    for kf in world.keyframes[2:]:
        kf.T_wc[:3, 3] += rng.normal(0, 0.02, 3)
    problem = window_problem(world, camera, window=4, fixed=2)
    robust = solve(problem)
    clean = solve(problem, reject=True)
    flagged = {
        (int(problem.observations[o, 0]), int(problem.keypoints[o]))
        for o in np.flatnonzero(clean.outlier)
    }
    # a point with two bad views of four may take a good one down with it: a few extra
    assert set(corrupted) <= flagged and len(flagged) <= len(corrupted) + 10
    assert not robust.outlier.any()

    def pose_error(solution) -> float:
        pairs = zip(solution.poses, truth, strict=True)
        return max(np.abs(T[:3, 3] - t[:3, 3]).max() for T, t in pairs)

    assert pose_error(clean) < pose_error(robust)
    apply(world, clean, problem.fixed, problem)
    for k, kp in corrupted:
        assert world.keyframes[k].point_ids[kp] == -1
    assert sum(int((kf.point_ids >= 0).sum()) for kf in world.keyframes) == 320 - len(flagged)
