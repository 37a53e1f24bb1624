"""Pose-only optimisation: recovery of a known pose, outliers, stereo, covariance; the
compiled rotation and linear solve against SciPy and LAPACK."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aeroinspect.slam.geometry import invert, project
from aeroinspect.slam.pose import _linearise, cholesky_solve, exp_so3, optimise_pose

K = np.array([[400.0, 0, 320], [0, 400.0, 240], [0, 0, 1]])
BF = 400.0 * 0.12


def scene(rng: np.random.Generator, n: int = 200):
    T_wc = np.eye(4)
    T_wc[:3, :3] = Rotation.from_rotvec([0.05, -0.1, 0.02]).as_matrix()
    T_wc[:3, 3] = [0.3, -0.1, 0.5]
    pc = np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-1.5, 1.5, n), rng.uniform(2, 8, n)])
    X = pc @ T_wc[:3, :3].T + T_wc[:3, 3]
    T_cw = invert(T_wc)
    uv, z = project(T_cw, X, K)
    return T_cw, X, uv, z


def perturbed(T_cw: np.ndarray) -> np.ndarray:
    D = np.eye(4)
    D[:3, :3] = Rotation.from_rotvec([0.02, 0.01, -0.015]).as_matrix()
    D[:3, 3] = [0.08, -0.05, 0.1]
    return D @ T_cw


def test_recovers_the_pose_and_rejects_outliers(rng: np.random.Generator) -> None:
    T_cw, X, uv, _ = scene(rng)
    noisy = uv + rng.normal(0, 0.5, uv.shape)
    bad = rng.choice(len(X), 40, replace=False)
    noisy[bad] += rng.uniform(20, 60, (40, 2)) * rng.choice([-1, 1], (40, 2))
    est = optimise_pose(perturbed(T_cw), X, noisy, np.ones(len(X)), K)
    assert np.linalg.norm(est.T_cw[:3, 3] - T_cw[:3, 3]) < 0.02
    assert not est.inlier[bad].any() and est.inliers >= 150
    assert np.all(np.isfinite(est.covariance)) and np.all(np.linalg.eigvalsh(est.covariance) > 0)


def test_stereo_tightens_the_position(rng: np.random.Generator) -> None:
    T_cw, X, uv, z = scene(rng)
    noise = rng.normal(0, 0.5, (len(X), 3))
    pix = uv + noise[:, :2]
    u_right = uv[:, 0] - BF / z + noise[:, 2]
    mono = optimise_pose(perturbed(T_cw), X, pix, np.ones(len(X)), K)
    stereo = optimise_pose(perturbed(T_cw), X, pix, np.ones(len(X)), K, u_right, BF)
    assert np.trace(stereo.covariance[:3, :3]) < 0.8 * np.trace(mono.covariance[:3, :3])
    assert np.linalg.norm(stereo.T_cw[:3, 3] - T_cw[:3, 3]) < 0.02


def test_covariance_matches_the_spread_of_estimates() -> None:
    """Over many noise draws, the spread of the estimated camera centre matches the
    predicted covariance (within 30 %)."""
    rng = np.random.default_rng(3)
    T_cw, X, uv, _ = scene(rng, 120)
    centres, covs = [], []
    for _ in range(60):
        pix = uv + rng.normal(0, 1.0, uv.shape)
        est = optimise_pose(T_cw, X, pix, np.ones(len(X)), K)
        centres.append(invert(est.T_cw)[:3, 3])
        covs.append(est.covariance[:3, :3])
    measured = np.trace(np.cov(np.array(centres).T))
    predicted = np.trace(np.mean(covs, axis=0))
    assert measured == pytest.approx(predicted, rel=0.3)


def test_too_few_matches_give_an_infinite_covariance(rng: np.random.Generator) -> None:
    T_cw, X, uv, _ = scene(rng, 5)
    est = optimise_pose(T_cw, X, uv, np.ones(5), K)
    assert np.all(np.isinf(est.covariance))


def test_kernel_gradient_matches_finite_differences(rng: np.random.Generator) -> None:
    """The numba kernel's g = Jᵀr is the gradient of ½Σχ² in (δθ, δc), for bearing and
    stereo matches, and H is symmetric positive definite."""
    T_cw, X, uv, z = scene(rng, 60)
    obs = np.column_stack([uv + rng.normal(0, 2.0, uv.shape), uv[:, 0] - BF / z])
    stereo = np.arange(len(X)) % 2 == 0
    w_sigma = 1.0 / rng.choice([1.0, 1.2, 1.44], len(X))
    R_wc, c = T_cw[:3, :3].T.copy(), -T_cw[:3, :3].T @ T_cw[:3, 3]
    use, none = np.ones(len(X), bool), np.zeros(len(X))

    def cost(delta: np.ndarray) -> float:
        R = Rotation.from_rotvec(delta[:3]).as_matrix() @ R_wc
        chi2 = _linearise(R, c + delta[3:], X, obs, stereo, w_sigma, K, BF, use, none)[2]
        return 0.5 * float(chi2.sum())

    H, g, _, _, used = _linearise(R_wc, c, X, obs, stereo, w_sigma, K, BF, use, none)
    eps = 1e-6
    numeric = np.array([(cost(eps * e) - cost(-eps * e)) / (2 * eps) for e in np.eye(6)])
    assert used == len(X)
    np.testing.assert_allclose(g, numeric, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(H, H.T)
    assert np.all(np.linalg.eigvalsh(H) > 0)


def test_the_compiled_rotation_and_solve_equal_scipy_and_lapack() -> None:
    rng = np.random.default_rng(3)
    for w in [*rng.normal(0, 1.0, (20, 3)), *rng.normal(0, 1e-9, (5, 3)), np.zeros(3)]:
        want = Rotation.from_rotvec(w).as_matrix()
        assert np.abs(exp_so3(np.asarray(w, float)) - want).max() < 1e-12
    for _ in range(20):
        A = rng.normal(size=(6, 6))
        A = A @ A.T + 1e-3 * np.eye(6)
        g = rng.normal(size=6)
        x, solved = cholesky_solve(A, g)
        assert solved and np.allclose(x, np.linalg.solve(A, g), rtol=1e-9, atol=1e-12)
    assert not cholesky_solve(np.zeros((6, 6)), np.ones(6))[1]  # not positive definite
