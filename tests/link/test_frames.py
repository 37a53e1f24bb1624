"""Camera frame → local NED, the covariance layout, the Appendix B datagram."""

import numpy as np
import pytest

from aeroinspect.errors import ConfigError
from aeroinspect.link.frames import (
    CAMERA_TO_BODY,
    camera_to_ned,
    covariance,
    parse_rotation,
    udp_text,
)


def pose(R: np.ndarray = np.eye(3), t=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def rot_y(a: float) -> np.ndarray:  # about the camera's y (down) axis: a turn to the right
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


@pytest.mark.parametrize(
    ("t_cam", "t_ned"),
    [((0, 0, 1), (1, 0, 0)), ((1, 0, 0), (0, 1, 0)), ((0, 1, 0), (0, 0, 1))],
)
def test_forward_camera_axes_map_to_ned(t_cam, t_ned) -> None:
    """Forward camera: optical axis → north (x), image right → east (y), image down → down."""
    out = camera_to_ned(pose(t=t_cam))
    assert np.allclose(out.position, t_ned) and np.allclose(out.rpy, 0)


def test_turning_right_is_positive_yaw() -> None:
    out = camera_to_ned(pose(rot_y(0.3)))
    assert np.allclose(out.rpy, [0, 0, 0.3])


def test_down_camera_moving_up_the_image_flies_north() -> None:
    # a down camera whose image top points at the nose: image "up" (−y) is north
    out = camera_to_ned(pose(t=(0, -1, 0)), CAMERA_TO_BODY["down"])
    assert np.allclose(out.position, [1, 0, 0])


def test_covariance_is_the_upper_triangle_of_a_diagonal() -> None:
    cov = covariance(100, sigma_position=0.02, sigma_angle=0.01)
    assert len(cov) == 21
    diagonal = [0, 6, 11, 15, 18, 20]
    assert np.allclose([cov[i] for i in diagonal], [4e-4] * 3 + [1e-4] * 3)
    assert all(cov[i] == 0 for i in range(21) if i not in diagonal)
    assert np.isclose(covariance(25)[0], 4 * cov[0])  # a quarter of the inliers: σ doubles


def test_udp_text_is_x_z_minus_y() -> None:
    assert udp_text(pose(t=(1.0, 2.0, 3.0))) == "1.000000 3.000000 -2.000000"
    assert udp_text(pose(t=(1.0, 2.0, 3.0)), scale=2.0) == "2.000000 6.000000 -4.000000"


def test_parse_rotation() -> None:
    assert np.array_equal(parse_rotation("forward"), CAMERA_TO_BODY["forward"])
    assert np.array_equal(parse_rotation("1 0 0 0 1 0 0 0 1"), np.eye(3))
    with pytest.raises(ConfigError, match="not a rotation"):
        parse_rotation("1 0 0 0 1 0 0 0 2")
    with pytest.raises(ConfigError, match="9 numbers"):
        parse_rotation("sideways")
