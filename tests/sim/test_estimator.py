"""The estimator fuses a late VO pose at the time its frame was taken."""

import numpy as np
from scipy.spatial.transform import Rotation

from aeroinspect.sim.estimator import Estimator


def _samples(n: int, seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    return [(np.array([0.0, 0.0, 9.81]) + rng.normal(0, 0.3, 3), rng.normal(0, 0.05, 3))
            for _ in range(n)]  # fmt: skip


def _pose(x: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec([0.0, 0.0, 0.02]).as_matrix()
    T[:3, 3] = [x, 0.01, -0.02]
    return T


def test_a_late_pose_gives_the_state_it_would_have_given_on_time() -> None:
    dt, samples = 0.004, _samples(100)
    on_time, late = Estimator(np.eye(4)), Estimator(np.eye(4))
    for k, (a, w) in enumerate(samples):
        for est in (on_time, late):
            est.predict(a, w, dt)
        if k == 40:  # the frame taken at sample 40's time
            on_time.update(_pose(0.05), 0.05)
        if k == 55:  # its pose arrives 60 ms later
            late.update(_pose(0.05), 0.05, at=40 * dt)
    np.testing.assert_allclose(late.pose(), on_time.pose(), atol=1e-12)
    np.testing.assert_allclose(late.velocity, on_time.velocity, atol=1e-12)
    np.testing.assert_allclose(late.gyro_bias, on_time.gyro_bias, atol=1e-12)
    # fused on arrival instead, as if it were of now, the state differs
    naive = Estimator(np.eye(4))
    for k, (a, w) in enumerate(samples):
        naive.predict(a, w, dt)
        if k == 55:
            naive.update(_pose(0.05), 0.05)
    assert np.abs(naive.velocity - on_time.velocity).max() > 1e-3


def test_a_pose_older_than_the_history_is_fused_now() -> None:
    est = Estimator(np.eye(4))
    for a, w in _samples(400):  # 1.6 s: the first 0.6 s have left the 1 s history
        est.predict(a, w, 0.004)
    before = est.position
    est.update(_pose(0.05), 0.05, at=0.1)
    assert est.position[0] > before[0]
