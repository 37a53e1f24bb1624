"""Messages ↔ arrays without cv_bridge, camera_info ↔ rig, and the frames MAVROS expects."""

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from aeroinspect.errors import InputError
from aeroinspect.link.frames import _rpy, camera_to_ned, camera_to_odometry

from .conftest import require_ros

require_ros()

from sensor_msgs.msg import CompressedImage, Image  # noqa: E402

from aeroinspect.ros import convert  # noqa: E402
from aeroinspect.ros.play import camera_info_of  # noqa: E402


def message(arr: np.ndarray, encoding: str, pad: int = 0, big: bool = False) -> Image:
    msg = Image()
    msg.height, msg.width = arr.shape[:2]
    msg.encoding, msg.is_bigendian = encoding, int(big)
    data = arr.astype(arr.dtype.newbyteorder(">" if big else "<")).reshape(arr.shape[0], -1)
    rows = np.hstack([data.view(np.uint8), np.zeros((arr.shape[0], pad), np.uint8)])
    msg.step, msg.data = rows.shape[1], rows.tobytes()
    return msg


def test_images_of_every_encoding_come_out_grey_or_bgr(rng) -> None:
    grey = rng.integers(0, 255, (6, 5), dtype=np.uint8)
    bgr = rng.integers(0, 255, (6, 5, 3), dtype=np.uint8)
    # rows padded beyond the pixels (step > width · channels) are cut
    assert np.array_equal(convert.image_array(message(grey, "mono8", pad=3), "t"), grey)
    assert np.array_equal(convert.image_array(message(bgr, "bgr8"), "t"), bgr)
    assert np.array_equal(convert.image_array(message(bgr[..., ::-1].copy(), "rgb8"), "t"), bgr)
    bgra = np.dstack([bgr, np.full((6, 5), 255, np.uint8)])
    assert np.array_equal(convert.image_array(message(bgra, "bgra8"), "t"), bgr)
    deep = rng.integers(0, 65535, (6, 5), dtype=np.uint16)
    for big in (False, True):  # 16-bit keeps its top byte, either byte order
        out = convert.image_array(message(deep, "mono16", pad=2, big=big), "t")
        assert out.dtype == np.uint8 and np.array_equal(out, (deep >> 8).astype(np.uint8))
    bayer = convert.image_array(message(grey, "bayer_rggb8"), "t")
    assert bayer.shape == (6, 5, 3)
    # round trip through the publisher's filler
    msg = Image()
    convert.fill_image(msg, bgr)
    assert msg.encoding == "bgr8" and np.array_equal(convert.image_array(msg, "t"), bgr)


def test_bad_images_are_clear_errors(rng) -> None:
    grey = rng.integers(0, 255, (6, 5), dtype=np.uint8)
    with pytest.raises(InputError, match=r"/cam0/image_raw: image encoding '32FC1' is not"):
        convert.image_array(message(grey.astype(np.float32), "32FC1"), "/cam0/image_raw")
    short = message(grey, "mono8")
    short.data = short.data[:-1]
    with pytest.raises(InputError, match=r"/c: a 5×6 mono8 image needs 6 rows of ≥ 5 bytes"):
        convert.image_array(short, "/c")
    jpeg = CompressedImage(format="jpeg", data=cv2.imencode(".png", grey)[1].tobytes())
    assert np.array_equal(convert.compressed_array(jpeg, "t"), grey)
    with pytest.raises(InputError, match="does not decode"):
        convert.compressed_array(CompressedImage(format="jpeg", data=b"not an image"), "/c")


def test_camera_info_round_trips_a_distorted_stereo_rig(shared_data) -> None:
    from aeroinspect.datasets.detect import open_dataset

    rig = open_dataset(shared_data / "euroc_v101_micro").rig
    left, right = camera_info_of(rig)
    back = convert.rig_from_camera_info(left, right, rig.rate)
    assert back.left == rig.left and back.right == rig.right
    np.testing.assert_allclose(back.T_right_left, rig.T_right_left, atol=1e-9)
    mono = convert.rig_from_camera_info(left)
    assert not mono.stereo and mono.left == rig.left
    right.P = [v if i != 3 else 0.0 for i, v in enumerate(right.P)]
    with pytest.raises(InputError, match="gives no baseline"):
        convert.rig_from_camera_info(left, right)
    with pytest.raises(InputError, match=r"a 640×480 image, but the calibration is for 752×480"):
        convert.check_size(rig, np.zeros((480, 640), np.uint8), "/cam0/image_raw")


def test_the_enu_pose_is_what_mavros_turns_into_the_mavlink_links_ned(rng) -> None:
    """MAVROS maps an ENU position to NED by (y, x, −z) and a FLU body to FRD by half a
    turn about x: what it forwards equals what our own MAVLink link sends."""
    enu_to_ned = convert.NED_TO_ENU  # its own inverse
    flu_to_frd = convert.FRD_TO_FLU
    for _ in range(20):
        T = np.eye(4)
        T[:3, :3] = Rotation.random(random_state=int(rng.integers(1 << 30))).as_matrix()
        T[:3, 3] = rng.normal(0, 2, 3)
        body = convert.body_pose_enu(T)
        ned = camera_to_ned(T)
        np.testing.assert_allclose(enu_to_ned @ body[:3, 3], ned.position, atol=1e-12)
        R_ned_frd = enu_to_ned @ body[:3, :3] @ flu_to_frd
        np.testing.assert_allclose(_rpy(R_ned_frd), ned.rpy, atol=1e-9)
    # the first pose: the body level at the origin, its nose along ENU y (MAVROS' north)
    first = convert.body_pose_enu(np.eye(4))
    np.testing.assert_allclose(first[:3, :3] @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    # the camera's optical axis is the body's x, its image down the body's −z
    cam = convert.camera_in_body()
    np.testing.assert_allclose(cam[:3, :3] @ [0, 0, 1], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(cam[:3, :3] @ [0, 1, 0], [0, 0, -1], atol=1e-12)


def test_covariance_and_twist_in_ros_frames() -> None:
    # the camera's depth (its z, the body's nose at the first pose) uncertain alone: in ENU
    # that is y (MAVROS' north); scaled by the monocular scale squared
    cov = np.zeros((6, 6))
    cov[2, 2] = 0.04
    out = np.array(convert.pose_covariance_enu(cov, scale=2.0)).reshape(6, 6)
    expected = np.zeros((6, 6))
    expected[1, 1] = 0.16
    np.testing.assert_allclose(out, expected, atol=1e-15)
    assert convert.pose_covariance_enu(None)[0] == -1.0
    assert convert.pose_covariance_enu(np.full((6, 6), np.nan))[0] == -1.0
    # a camera flying along its optical axis turning about its y (image down): forward and
    # yawing right in FRD, so forward and a negative yaw rate in FLU
    T = np.eye(4)
    lin, ang = convert.body_twist(T, np.array([0, 0, 1.0, 0, 0.1, 0]))
    np.testing.assert_allclose(lin, [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(ang, [0, 0, -0.1], atol=1e-12)
    frd = camera_to_odometry(T, np.array([0, 0, 1.0, 0, 0.1, 0]))
    np.testing.assert_allclose(convert.FRD_TO_FLU @ frd.velocity, lin, atol=1e-12)
    assert convert.body_twist(T, None) is None
