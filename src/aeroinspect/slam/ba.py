"""Local bundle adjustment over a window of keyframes (ORB-SLAM's LocalMapping).

Keyframes of the window and the points they observe are optimised together; the oldest
keyframe(s) of the window are held fixed, which fixes the gauge, and so
are the keyframes just before the window, through their observations of the window's
points (ORB-SLAM's fixed keyframes: they tie the window to the map it grew from). Stereo
observations become stereo factors (left and right column, row), the others monocular
projection factors; both use a Huber loss whose scale grows with the keypoint's octave.

The work is three steps: :func:`window_problem` copies what the optimiser needs out of
the map (plain arrays), :func:`solve` optimises it, :func:`apply` writes the result back.
The solver is a compiled Levenberg–Marquardt that eliminates the points (the Schur
complement, as g2o and Ceres do for BA); the same problem as a GTSAM factor graph is the
reference it is tested against, and a setting (``TrackerConfig.ba_solver``).
By default it runs on a thread beside tracking (:mod:`aeroinspect.slam.mapping`: the
compiled solver releases the GIL), its late result carried onto what tracking added
meanwhile; ``TrackerConfig(mapping="inline")`` solves it at the keyframe instead. (A worker
process was tried before and measured slower and less accurate on 2 cores: its results came
several frames late and were applied without that correction.)
"""

import math
from dataclasses import dataclass, replace

import gtsam
import numba as nb
import numpy as np

from aeroinspect.slam.frame import StereoCamera
from aeroinspect.slam.geometry import CHI2_2DOF
from aeroinspect.slam.map import Map
from aeroinspect.slam.pose import CHI2_3DOF, cholesky_solve, exp_so3, residual_jacobian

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
    keypoints: np.ndarray | None = None  # per observation: its keypoint in the keyframe


@dataclass(frozen=True)
class WindowSolution:
    """Optimised poses and points; ``outlier (M,)``: the observations that the second pass
    left out (all False without outlier rejection)."""

    keyframe_ids: np.ndarray
    poses: np.ndarray
    point_ids: np.ndarray
    points: np.ndarray
    error: float
    outlier: np.ndarray | None = None


def window_problem(
    world: Map,
    camera: StereoCamera,
    window: int,
    iterations: int = 10,
    fixed: int = 1,
    outside: int = 0,
    anchored: np.ndarray | None = None,
) -> WindowProblem | None:
    """The last ``window`` keyframes and the points they observe, and (held fixed, with
    their observations of those points only) up to ``outside`` keyframes before the
    window: ORB-SLAM's fixed keyframes that see local points. For the point ids in
    ``anchored`` (sorted) also the keyframe that made each, wherever it lies (loop
    closure: points of the old map fused into the window stay tied to the old keyframes
    that saw them). None when the window has no free keyframe."""
    local = world.keyframes[-window:]
    if len(local) <= fixed:
        return None
    older = world.keyframes[max(0, len(world.keyframes) - window - outside) : -window]
    inside = np.unique(np.concatenate([kf.point_ids[kf.point_ids >= 0] for kf in local]))
    if anchored is not None and len(anchored):
        have = {kf.id for kf in older + local}
        old = inside[np.isin(inside, anchored, assume_unique=True)]
        makers = set(np.unique(world.origin[old]).tolist()) - have
        older = [kf for kf in world.keyframes[:-window] if kf.id in makers] + older
    keyframes, fixed = older + local, fixed + len(older)
    rows, pids, kps = [], [], []
    for k, kf in enumerate(keyframes):
        i = np.flatnonzero(kf.point_ids >= 0)
        if k < len(older):
            i = i[np.isin(kf.point_ids[i], inside)]
        pids.append(kf.point_ids[i])
        kps.append(i)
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
    keypoints = np.concatenate(kps)[shared[inverse]]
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
        keypoints,
    )


@nb.njit(cache=True, nogil=True)
def _chi2(R, c, X, kf, pt, meas, stereo, ws, K, bf):
    """Whitened squared residual of every observation (inf behind its camera)."""
    J = np.empty((3, 9))
    r = np.zeros(3)
    a = np.empty((3, 3))
    out = np.empty(kf.shape[0])
    for o in range(kf.shape[0]):
        i, j = kf[o], pt[o]
        z = residual_jacobian(R[i], c[i], X[j], meas[o], stereo[o], ws[o], K, bf, J, r, a, False)
        out[o] = r[0] * r[0] + r[1] * r[1] + r[2] * r[2] if z > 0.0 else np.inf
    return out


@nb.njit(cache=True, nogil=True)
def _cost(R, c, X, kf, pt, meas, stereo, ws, K, bf, huber):
    """GTSAM's graph error: Σ ρ(‖r‖) with Huber's ρ(e) = e²/2 (e ≤ k), k·e − k²/2; an
    observation behind its camera costs as a residual of 2·fx (GTSAM's projection factor)."""
    chi2 = _chi2(R, c, X, kf, pt, meas, stereo, ws, K, bf)
    total = 0.0
    for o in range(kf.shape[0]):
        e = np.sqrt(chi2[o]) if np.isfinite(chi2[o]) else 2.0 * K[0, 0] * ws[o] * np.sqrt(2.0)
        k = huber[o]
        total += 0.5 * e * e if e <= k else k * e - 0.5 * k * k
    return total


@nb.njit(cache=True, nogil=True)
def _inv3(A: np.ndarray, out: np.ndarray) -> bool:
    """out = A⁻¹ for a 3×3 A; False where A is (near) singular."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    scale = abs(A[0, 0]) + abs(A[1, 1]) + abs(A[2, 2])
    if not abs(det) > 1e-12 * scale * scale * scale:
        return False
    out[0, 0], out[1, 0], out[2, 0] = c00 / det, c01 / det, c02 / det
    out[0, 1] = (A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2]) / det
    out[1, 1] = (A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0]) / det
    out[2, 1] = (A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1]) / det
    out[0, 2] = (A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1]) / det
    out[1, 2] = (A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2]) / det
    out[2, 2] = (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]) / det
    return True


@nb.njit(cache=True, nogil=True)
def _schur_lm(R, c, X, kf, pt, start, meas, stereo, ws, free, K, bf, huber, iterations, tol):
    """Levenberg–Marquardt on the window with the points eliminated (Schur complement):
    each iteration builds the normal equations (IRLS weights of Huber's loss), reduces
    them to the free poses' 6F×6F system, solves it by Cholesky and back-substitutes the
    points; a step that does not lower the cost is retried with 10× the damping
    (λ added to the diagonal, as GTSAM does). Observations are sorted by point,
    ``start`` (N + 1) their offsets. Returns the poses, points and final cost."""
    F = 0
    for i in range(free.shape[0]):
        F = max(F, free[i] + 1)
    N, M = X.shape[0], kf.shape[0]
    cost = _cost(R, c, X, kf, pt, meas, stereo, ws, K, bf, huber)
    lam, decrease = 1e-5, 0.0
    J = np.empty((3, 9))
    r = np.zeros(3)
    sa = np.empty((3, 3))
    for _ in range(iterations):
        Hpp = np.zeros((6 * F, 6 * F))
        gp = np.zeros(6 * F)
        Hll = np.zeros((N, 3, 3))
        gl = np.zeros((N, 3))
        Hpl = np.zeros((M, 6, 3))
        Wo = np.zeros((M, 6, 3))
        for o in range(M):
            i, j = kf[o], pt[o]
            z = residual_jacobian(R[i], c[i], X[j], meas[o], stereo[o], ws[o], K, bf, J, r, sa)
            if not z > 0.0:
                continue
            m = 3 if stereo[o] else 2
            e = np.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
            w = 1.0 if e <= huber[o] else huber[o] / e
            f = free[i]
            for a in range(3):
                for k in range(m):
                    gl[j, a] += w * J[k, 6 + a] * r[k]
                for b in range(3):
                    s = 0.0
                    for k in range(m):
                        s += J[k, 6 + a] * J[k, 6 + b]
                    Hll[j, a, b] += w * s
            if f < 0:
                continue
            for a in range(6):
                s = 0.0
                for k in range(m):
                    s += J[k, a] * r[k]
                gp[6 * f + a] += w * s
                for b in range(6):
                    s = 0.0
                    for k in range(m):
                        s += J[k, a] * J[k, b]
                    Hpp[6 * f + a, 6 * f + b] += w * s
                for b in range(3):
                    s = 0.0
                    for k in range(m):
                        s += J[k, a] * J[k, 6 + b]
                    Hpl[o, a, b] = w * s
        while True:
            S = Hpp.copy()
            for a in range(6 * F):
                S[a, a] += lam
            rhs = gp.copy()
            Vinv = np.zeros((N, 3, 3))
            ok = np.zeros(N, np.bool_)
            D = np.empty((3, 3))
            for j in range(N):
                for a in range(3):
                    for b in range(3):
                        D[a, b] = Hll[j, a, b]
                    D[a, a] += lam
                ok[j] = _inv3(D, Vinv[j])
                if not ok[j]:
                    continue
                for o in range(start[j], start[j + 1]):
                    if free[kf[o]] < 0:
                        continue
                    fa = 6 * free[kf[o]]
                    for a in range(6):
                        for b in range(3):
                            Wo[o, a, b] = (
                                Hpl[o, a, 0] * Vinv[j, 0, b]
                                + Hpl[o, a, 1] * Vinv[j, 1, b]
                                + Hpl[o, a, 2] * Vinv[j, 2, b]
                            )
                        rhs[fa + a] -= (
                            Wo[o, a, 0] * gl[j, 0] + Wo[o, a, 1] * gl[j, 1] + Wo[o, a, 2] * gl[j, 2]
                        )
                    for o2 in range(start[j], start[j + 1]):
                        if free[kf[o2]] < 0:
                            continue
                        fb = 6 * free[kf[o2]]
                        for a in range(6):
                            for b in range(6):
                                S[fa + a, fb + b] -= (
                                    Wo[o, a, 0] * Hpl[o2, b, 0]
                                    + Wo[o, a, 1] * Hpl[o2, b, 1]
                                    + Wo[o, a, 2] * Hpl[o2, b, 2]
                                )
            dp, solved = cholesky_solve(S, -rhs)
            if solved:
                R2, c2, X2 = R.copy(), c.copy(), X.copy()
                for i in range(free.shape[0]):
                    f = free[i]
                    if f >= 0:
                        R2[i] = exp_so3(dp[6 * f : 6 * f + 3]) @ R[i]
                        c2[i] = c[i] + dp[6 * f + 3 : 6 * f + 6]
                for j in range(N):
                    if not ok[j]:
                        continue
                    v = -gl[j]
                    for o in range(start[j], start[j + 1]):
                        f = free[kf[o]]
                        if f >= 0:
                            for b in range(3):
                                for a in range(6):
                                    v[b] -= Hpl[o, a, b] * dp[6 * f + a]
                    for b in range(3):
                        X2[j, b] = (
                            X[j, b]
                            + Vinv[j, b, 0] * v[0]
                            + Vinv[j, b, 1] * v[1]
                            + Vinv[j, b, 2] * v[2]
                        )
                new = _cost(R2, c2, X2, kf, pt, meas, stereo, ws, K, bf, huber)
                if new < cost:
                    R, c, X = R2, c2, X2
                    decrease = cost - new
                    cost = new
                    lam = max(lam / 10.0, 1e-12)
                    break
            lam *= 10.0
            if lam > 1e8:
                return R, c, X, cost
        if decrease <= tol * cost or decrease <= tol:
            break
    return R, c, X, cost


def _robust(sigma: float, dims: int, k: float) -> gtsam.noiseModel.Base:
    base = gtsam.noiseModel.Isotropic.Sigma(dims, sigma)
    return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(k), base)


SOLVERS = ("schur", "gtsam")


def _arrays(problem: WindowProblem) -> tuple:
    """The observations as the kernels take them, in the problem's order."""
    obs = problem.observations
    stereo = np.isfinite(obs[:, 4])
    meas = np.column_stack([obs[:, 2], obs[:, 3], np.where(stereo, obs[:, 4], 0.0)])
    return obs[:, 0].astype(np.int64), obs[:, 1].astype(np.int64), meas, stereo, 1.0 / obs[:, 5]


def solve(
    problem: WindowProblem, solver: str = "schur", tolerance: float = 1e-5, reject: bool = False
) -> WindowSolution:
    """Levenberg–Marquardt on the problem: ``schur``, the compiled kernel above, or
    ``gtsam``, the same graph in GTSAM (the reference the kernel is tested against:
    the same minimum; on the rendered room's monocular windows, ~5500 observations, 8 ms
    against 97 ms: GTSAM's generic elimination takes ~25 ms a linear solve, and the
    Python loop that builds its graph ~28 ms). Both stop when a step lowers the error by
    less than ``tolerance`` (relative, and absolute).

    ``reject``: ORB-SLAM's LocalBundleAdjustment: after the Huber-weighted pass, every
    observation whose χ² exceeds the 95 % gate (5.991 for two coordinates, 7.815 for
    three), or that lies behind its camera, is left out, and a second pass without the
    robust loss optimises the rest (points left with fewer than two observations keep
    the first pass's position); the solution names the observations left out."""
    if solver not in SOLVERS:
        raise ValueError(f"unknown BA solver {solver!r}: one of {', '.join(SOLVERS)}")
    first = _solve_once(problem, solver, tolerance, robust=True)
    none = np.zeros(len(problem.observations), bool)
    if not reject or len(problem.observations) == 0:
        return replace(first, outlier=none)
    kf, pt, meas, stereo, ws = _arrays(problem)
    cam = problem.camera
    chi2 = _chi2(
        np.ascontiguousarray(first.poses[:, :3, :3]),
        np.ascontiguousarray(first.poses[:, :3, 3]),
        np.ascontiguousarray(first.points),
        kf,
        pt,
        meas,
        stereo,
        ws,
        cam.K,
        float(cam.fx * cam.baseline),
    )
    outlier = ~(chi2 <= np.where(stereo, CHI2_3DOF, CHI2_2DOF))
    if not outlier.any():
        return replace(first, outlier=none)
    counts = np.bincount(pt[~outlier], minlength=len(problem.points))
    keep_point = counts >= 2
    keep = ~outlier & keep_point[pt]
    remap = np.cumsum(keep_point) - 1
    observations = problem.observations[keep].copy()
    observations[:, 1] = remap[pt[keep]]
    sub = replace(
        problem,
        poses=first.poses,
        point_ids=problem.point_ids[keep_point],
        points=first.points[keep_point],
        observations=observations,
        keypoints=None,
    )
    second = _solve_once(sub, solver, tolerance, robust=False)
    points = first.points.copy()
    points[keep_point] = second.points
    return WindowSolution(
        problem.keyframe_ids, second.poses, problem.point_ids, points, second.error, outlier
    )


def _solve_once(
    problem: WindowProblem, solver: str, tolerance: float, robust: bool
) -> WindowSolution:
    if solver == "gtsam":
        return _solve_gtsam(problem, tolerance, robust)
    order = np.argsort(problem.observations[:, 1], kind="stable")
    kf, pt, meas, stereo, ws = (a[order] for a in _arrays(problem))
    free = np.arange(len(problem.poses)) - problem.fixed
    free[: problem.fixed] = -1
    cam = problem.camera
    huber = np.where(stereo, HUBER_STEREO, HUBER_MONO) if robust else np.full(len(kf), np.inf)
    R, c, X, cost = _schur_lm(
        np.ascontiguousarray(problem.poses[:, :3, :3]),
        np.ascontiguousarray(problem.poses[:, :3, 3]),
        np.ascontiguousarray(problem.points, dtype=np.float64),
        kf,
        pt,
        np.searchsorted(pt, np.arange(len(problem.points) + 1)),
        meas,
        stereo,
        ws,
        free,
        cam.K,
        float(cam.fx * cam.baseline),
        huber,
        problem.iterations,
        tolerance,
    )
    poses = np.tile(np.eye(4), (len(R), 1, 1))
    poses[:, :3, :3], poses[:, :3, 3] = R, c
    return WindowSolution(problem.keyframe_ids, poses, problem.point_ids, X, float(cost))


def _solve_gtsam(problem: WindowProblem, tolerance: float, robust: bool) -> WindowSolution:
    """Levenberg–Marquardt on the problem's factor graph in GTSAM."""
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
            noises[key] = (
                _robust(sigma, key[1], HUBER_STEREO if stereo else HUBER_MONO)
                if robust
                else gtsam.noiseModel.Isotropic.Sigma(key[1], sigma)
            )
        noise, pose, point = noises[key], poses[int(k)], landmarks[int(p)]
        if stereo:
            measured = gtsam.StereoPoint2(u, ur, v)
            graph.add(gtsam.GenericStereoFactor3D(measured, noise, pose, point, Ks))
        else:
            measured = gtsam.Point2(u, v)
            graph.add(gtsam.GenericProjectionFactorCal3_S2(measured, noise, pose, point, K))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(problem.iterations)
    params.setRelativeErrorTol(tolerance)
    params.setAbsoluteErrorTol(tolerance)
    result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
    poses = np.array([result.atPose3(X(k)).matrix() for k in range(len(problem.poses))])
    points = np.array([result.atPoint3(L(p)) for p in range(len(problem.points))])
    return WindowSolution(
        problem.keyframe_ids, poses, problem.point_ids, points, float(graph.error(result))
    )


def apply(
    world: Map, solution: WindowSolution, fixed: int, problem: WindowProblem | None = None
) -> np.ndarray | None:
    """Write the optimised poses (not the fixed ones) and points back into the map, and
    with ``problem`` erase the observations the solution left out as outliers from their
    keyframes (ORB-SLAM erases them from keyframe and point alike); returns the
    correction T_new · T_old⁻¹ of the newest keyframe of the window (None when that
    keyframe has been culled meanwhile)."""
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
    if problem is not None and solution.outlier is not None and solution.outlier.any():
        rows = np.flatnonzero(solution.outlier)
        k_index = problem.observations[rows, 0].astype(np.int64)
        pids = problem.point_ids[problem.observations[rows, 1].astype(np.int64)]
        for k, kp, pid in zip(k_index, problem.keypoints[rows], pids, strict=True):
            kf = by_id.get(int(problem.keyframe_ids[k]))
            if kf is not None and kf.point_ids[kp] == pid:
                kf.point_ids[kp] = -1
    return correction


def local_bundle_adjustment(
    world: Map,
    camera: StereoCamera,
    window: int,
    iterations: int = 10,
    fixed: int = 1,
    outside: int = 0,
    solver: str = "schur",
    reject: bool = False,
    anchored: np.ndarray | None = None,
) -> float:
    """Optimise the last ``window`` keyframes and their points in place, the oldest
    ``fixed`` of them held (1 for stereo; 2 for monocular, whose scale is free too), with
    up to ``outside`` earlier keyframes held as well (:func:`window_problem`); returns the
    final graph error (for logging)."""
    problem = window_problem(world, camera, window, iterations, fixed, outside, anchored)
    if problem is None:
        return 0.0
    solution = solve(problem, solver, reject=reject)
    apply(world, solution, problem.fixed, problem)
    return solution.error
