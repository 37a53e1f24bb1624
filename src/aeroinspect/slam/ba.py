"""Local bundle adjustment in GTSAM over a window of keyframes (ORB-SLAM's LocalMapping).

Keyframes of the window and the points they observe are optimised together; the oldest
keyframe(s) of the window are held fixed (a strong prior), which fixes the gauge, and so
are the keyframes just before the window, through their observations of the window's
points (ORB-SLAM's fixed keyframes: they tie the window to the map it grew from). Stereo
observations become stereo factors (left and right column, row), the others monocular
projection factors; both use a Huber loss whose scale grows with the keypoint's octave.

The work is three steps: :func:`window_problem` copies what the optimiser needs out of
the map (plain arrays), :func:`solve` optimises it, :func:`apply` writes the result back.
It runs inline, at each keyframe: solving it in a worker process while tracking went on
was measured slower and less accurate on 2 cores (see the README).
"""

import math
from dataclasses import dataclass

import gtsam
import numpy as np

from aeroinspect.slam.frame import StereoCamera
from aeroinspect.slam.map import Map

HUBER_MONO = np.sqrt(5.991)
HUBER_STEREO = np.sqrt(7.815)


@dataclass(frozen=True)
class WindowProblem:
    """A local BA problem as arrays: keyframe ids and poses (the first ``fixed`` held),
    point ids and positions, and one row per observation (keyframe index into
    ``keyframe_ids``, point index into ``point_ids``, u, v, u_right (NaN: monocular),
    sigma)."""

    keyframe_ids: np.ndarray
    poses: np.ndarray
    fixed: int
    point_ids: np.ndarray
    points: np.ndarray
    observations: np.ndarray
    camera: StereoCamera
    iterations: int


@dataclass(frozen=True)
class WindowSolution:
    keyframe_ids: np.ndarray
    poses: np.ndarray
    point_ids: np.ndarray
    points: np.ndarray
    error: float


def window_problem(
    world: Map,
    camera: StereoCamera,
    window: int,
    iterations: int = 10,
    fixed: int = 1,
    outside: int = 0,
) -> WindowProblem | None:
    """The last ``window`` keyframes and the points they observe, and (held fixed, with
    their observations of those points only) up to ``outside`` keyframes before the
    window: ORB-SLAM's fixed keyframes that see local points. None when the window has
    no free keyframe."""
    local = world.keyframes[-window:]
    if len(local) <= fixed:
        return None
    older = world.keyframes[max(0, len(world.keyframes) - window - outside) : -window]
    inside = np.unique(np.concatenate([kf.point_ids[kf.point_ids >= 0] for kf in local]))
    keyframes, fixed = older + local, fixed + len(older)
    rows, pids = [], []
    for k, kf in enumerate(keyframes):
        i = np.flatnonzero(kf.point_ids >= 0)
        if k < len(older):
            i = i[np.isin(kf.point_ids[i], inside)]
        pids.append(kf.point_ids[i])
        rows.append(
            np.column_stack(
                [np.full(len(i), k), np.zeros(len(i)), kf.xy[i], kf.u_right[i], kf.scale[i]]
            )
        )
    point_ids, inverse, counts = np.unique(
        np.concatenate(pids), return_inverse=True, return_counts=True
    )
    # a point seen by one keyframe is free to fit that view exactly: its observation says
    # nothing about the poses, and only slows the solver down
    shared = counts >= 2
    remap = np.cumsum(shared) - 1
    observations = np.vstack(rows)[shared[inverse]]
    observations[:, 1] = remap[inverse[shared[inverse]]]
    point_ids = point_ids[shared]
    return WindowProblem(
        np.array([kf.id for kf in keyframes]),
        np.array([kf.T_wc for kf in keyframes]),
        fixed,
        point_ids,
        world.positions[point_ids].copy(),
        observations,
        camera,
        iterations,
    )


def _robust(sigma: float, dims: int, k: float) -> gtsam.noiseModel.Base:
    base = gtsam.noiseModel.Isotropic.Sigma(dims, sigma)
    return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(k), base)


def solve(problem: WindowProblem) -> WindowSolution:
    """Levenberg–Marquardt on the problem's factor graph."""
    cam = problem.camera
    K = gtsam.Cal3_S2(cam.fx, cam.fy, 0.0, cam.cx, cam.cy)
    Ks = gtsam.Cal3_S2Stereo(cam.fx, cam.fy, 0.0, cam.cx, cam.cy, cam.baseline)
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    X, L = gtsam.symbol_shorthand.X, gtsam.symbol_shorthand.L
    for k, T in enumerate(problem.poses):
        values.insert(X(k), gtsam.Pose3(T))
    prior = gtsam.noiseModel.Isotropic.Sigma(6, 1e-6)
    for k in range(problem.fixed):
        graph.add(gtsam.PriorFactorPose3(X(k), gtsam.Pose3(problem.poses[k]), prior))
    landmarks = [L(p) for p in range(len(problem.points))]
    for key, X_w in zip(landmarks, problem.points, strict=True):
        values.insert(key, gtsam.Point3(X_w))
    poses = [X(k) for k in range(len(problem.poses))]
    noises: dict[tuple[float, int], gtsam.noiseModel.Base] = {}
    # plain Python floats: iterating the array's rows costs more than building the graph
    for k, p, u, v, ur, sigma in problem.observations.tolist():
        stereo = math.isfinite(ur)
        key = (sigma, 3 if stereo else 2)
        if key not in noises:
            noises[key] = _robust(sigma, key[1], HUBER_STEREO if stereo else HUBER_MONO)
        noise, pose, point = noises[key], poses[int(k)], landmarks[int(p)]
        if stereo:
            measured = gtsam.StereoPoint2(u, ur, v)
            graph.add(gtsam.GenericStereoFactor3D(measured, noise, pose, point, Ks))
        else:
            measured = gtsam.Point2(u, v)
            graph.add(gtsam.GenericProjectionFactorCal3_S2(measured, noise, pose, point, K))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(problem.iterations)
    result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
    poses = np.array([result.atPose3(X(k)).matrix() for k in range(len(problem.poses))])
    points = np.array([result.atPoint3(L(p)) for p in range(len(problem.points))])
    return WindowSolution(
        problem.keyframe_ids, poses, problem.point_ids, points, float(graph.error(result))
    )


def apply(world: Map, solution: WindowSolution, fixed: int) -> np.ndarray | None:
    """Write the optimised poses (not the fixed ones) and points back into the map;
    returns the correction T_new · T_old⁻¹ of the newest keyframe of the window (None
    when that keyframe has been culled meanwhile)."""
    by_id = {kf.id: kf for kf in world.keyframes}
    correction = None
    for kid, T in zip(solution.keyframe_ids[fixed:], solution.poses[fixed:], strict=True):
        kf = by_id.get(int(kid))
        if kf is None:
            continue
        if kid == solution.keyframe_ids[-1]:
            correction = T @ np.linalg.inv(kf.T_wc)
        kf.T_wc = T
    world.positions[solution.point_ids] = solution.points
    return correction


def local_bundle_adjustment(
    world: Map,
    camera: StereoCamera,
    window: int,
    iterations: int = 10,
    fixed: int = 1,
    outside: int = 0,
) -> float:
    """Optimise the last ``window`` keyframes and their points in place, the oldest
    ``fixed`` of them held (1 for stereo; 2 for monocular, whose scale is free too), with
    up to ``outside`` earlier keyframes held as well (:func:`window_problem`); returns the
    final graph error (for logging)."""
    problem = window_problem(world, camera, window, iterations, fixed, outside)
    if problem is None:
        return 0.0
    solution = solve(problem)
    apply(world, solution, problem.fixed)
    return solution.error
