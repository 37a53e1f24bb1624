"""Local bundle adjustment: a perturbed window converges back to the true poses."""

import numpy as np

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
