"""Pose helpers: rigid transforms and rotation vectors."""

import numpy as np

from aeroinspect.slam.geometry import from_rvec, invert, to_rvec


def pose(rng: np.random.Generator) -> np.ndarray:
    return from_rvec(rng.normal(0, 0.2, 3), rng.normal(0, 0.3, 3))


def test_invert_and_rvec_round_trip(rng: np.random.Generator) -> None:
    T = pose(rng)
    np.testing.assert_allclose(invert(T) @ T, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(from_rvec(*to_rvec(T)), T, atol=1e-12)
