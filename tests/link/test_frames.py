"""Camera frame → local NED, the covariance layout, the Appendix B datagram."""

import numpy as np
import pytest

from aeroinspect.errors import ConfigError
from aeroinspect.link.frames import (
    CAMERA_TO_BODY,
    camera_to_ned,
    covariance,
    gravity_in_camera,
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


@pytest.mark.parametrize("mount", ["forward", "down"])
def test_gravity_from_the_autopilots_roll_and_pitch_is_the_cameras(mount) -> None:
    """For camera poses turned every way from a level start, the roll and pitch that
    ``camera_to_ned`` reports give back, through ``gravity_in_camera``, NED's down as
    seen in that camera (``R_wcᵀ R_bcᵀ e_z``); a level forward camera sees it along +y."""
    from scipy.spatial.transform import Rotation

    R_bc = CAMERA_TO_BODY[mount]
    assert np.allclose(gravity_in_camera(0.0, 0.0), [0.0, 1.0, 0.0])
    for R in Rotation.random(20, random_state=0).as_matrix():
        roll, pitch, _ = camera_to_ned(pose(R), R_bc).rpy
        expected = R.T @ R_bc.T @ [0.0, 0.0, 1.0]
        assert np.allclose(gravity_in_camera(roll, pitch, R_bc), expected, atol=1e-9)


def test_covariance_is_carried_into_ned_and_euler_angles() -> None:
    from scipy.spatial.transform import Rotation

    cov = np.diag([1e-4, 4e-4, 9e-4, 1e-6, 4e-6, 9e-6])  # camera x y z, world-frame rotation
    out = covariance(cov, pose(), CAMERA_TO_BODY["forward"])
    assert len(out) == 21
    diagonal = [0, 6, 11, 15, 18, 20]
    # forward camera: NED x = camera z, y = camera x, z = camera y; at a level pose the
    # ZYX angles are the rotations about those same axes
    assert np.allclose([out[i] for i in diagonal], [9e-4, 1e-4, 4e-4, 9e-6, 1e-6, 4e-6])
    assert np.isclose(covariance(cov, pose(), scale=2.0)[0], 4 * 9e-4)
    # at a yawed pose the world-frame rotation spreads over the angles: compare with a
    # Monte Carlo draw of perturbed rotations
    T = pose()
    T[:3, :3] = Rotation.from_euler("y", 0.5).as_matrix()  # camera yawed about its y (down)
    rng = np.random.default_rng(0)
    R_bc = CAMERA_TO_BODY["forward"]
    draws = rng.multivariate_normal(np.zeros(3), cov[3:, 3:], 20000)
    angles = [
        camera_to_ned(np.block([[Rotation.from_rotvec(w).as_matrix() @ T[:3, :3], np.zeros((3, 1))],
                                [np.zeros((1, 3)), np.ones((1, 1))]]), R_bc).rpy
        for w in draws
    ]  # fmt: skip
    full = np.zeros((6, 6))
    full[np.triu_indices(6)] = covariance(cov, T, R_bc)
    assert np.allclose(np.diag(full)[3:], np.var(angles, axis=0), rtol=0.05)
    assert np.isnan(covariance(np.full((6, 6), np.inf), T)[0])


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
