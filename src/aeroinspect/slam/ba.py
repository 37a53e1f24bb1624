"""Local bundle adjustment in GTSAM over a window of keyframes (ORB-SLAM's LocalMapping).

Keyframes of the window and the points they observe are optimised together; the oldest
keyframe of the window is held fixed (a strong prior), which fixes the gauge. Stereo
observations become stereo factors (left and right column, row), the others monocular
projection factors; both use a Huber loss whose scale grows with the keypoint's octave.
"""

import gtsam
import numpy as np

from aeroinspect.slam.frame import StereoCamera
from aeroinspect.slam.map import Map

HUBER_MONO = np.sqrt(5.991)
HUBER_STEREO = np.sqrt(7.815)


def _robust(sigma: float, dims: int, k: float) -> gtsam.noiseModel.Base:
    base = gtsam.noiseModel.Isotropic.Sigma(dims, sigma)
    return gtsam.noiseModel.Robust.Create(gtsam.noiseModel.mEstimator.Huber.Create(k), base)


def local_bundle_adjustment(
    world: Map, camera: StereoCamera, window: int, iterations: int = 10, fixed: int = 1
) -> float:
    """Optimise the last ``window`` keyframes and their points in place, the oldest
    ``fixed`` of them held (1 for stereo; 2 for monocular, whose scale is free too);
    returns the final graph error (for logging)."""
    keyframes = world.keyframes[-window:]
    if len(keyframes) <= fixed:
        return 0.0
    K = gtsam.Cal3_S2(camera.fx, camera.fy, 0.0, camera.cx, camera.cy)
    Ks = gtsam.Cal3_S2Stereo(camera.fx, camera.fy, 0.0, camera.cx, camera.cy, camera.baseline)
    graph, values = gtsam.NonlinearFactorGraph(), gtsam.Values()
    X, L = gtsam.symbol_shorthand.X, gtsam.symbol_shorthand.L
    for kf in keyframes:
        values.insert(X(kf.id), gtsam.Pose3(kf.T_wc))
    for kf in keyframes[:fixed]:
        prior = gtsam.noiseModel.Isotropic.Sigma(6, 1e-6)
        graph.add(gtsam.PriorFactorPose3(X(kf.id), gtsam.Pose3(kf.T_wc), prior))
    seen: set[int] = set()
    for kf in keyframes:
        observed = np.flatnonzero(kf.point_ids >= 0)
        for i in observed:
            pid = int(kf.point_ids[i])
            u, v = kf.xy[i]
            sigma = float(kf.scale[i])
            if np.isfinite(kf.u_right[i]):
                graph.add(
                    gtsam.GenericStereoFactor3D(
                        gtsam.StereoPoint2(u, kf.u_right[i], v),
                        _robust(sigma, 3, HUBER_STEREO),
                        X(kf.id),
                        L(pid),
                        Ks,
                    )
                )
            else:
                graph.add(
                    gtsam.GenericProjectionFactorCal3_S2(
                        gtsam.Point2(u, v), _robust(sigma, 2, HUBER_MONO), X(kf.id), L(pid), K
                    )
                )
            if pid not in seen:
                seen.add(pid)
                values.insert(L(pid), gtsam.Point3(world.positions[pid]))
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(iterations)
    result = gtsam.LevenbergMarquardtOptimizer(graph, values, params).optimize()
    for kf in keyframes[fixed:]:
        kf.T_wc = result.atPose3(X(kf.id)).matrix()
    for pid in seen:
        world.positions[pid] = result.atPoint3(L(pid))
    return float(graph.error(result))
