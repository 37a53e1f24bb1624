"""ROS 1 and ROS 2 bags written with rosbags read back as the same frames."""

from pathlib import Path

import cv2
import numpy as np
import pytest
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import Writer as Writer2
from rosbags.typesys import Stores, get_typestore

from aeroinspect.datasets.detect import open_dataset
from aeroinspect.datasets.synthetic import inspection_scene
from aeroinspect.errors import InputError

STORE = get_typestore(Stores.ROS2_HUMBLE)
Image = STORE.types["sensor_msgs/msg/Image"]
Compressed = STORE.types["sensor_msgs/msg/CompressedImage"]
CameraInfo = STORE.types["sensor_msgs/msg/CameraInfo"]
Header = STORE.types["std_msgs/msg/Header"]
Time = STORE.types["builtin_interfaces/msg/Time"]
ROI = STORE.types["sensor_msgs/msg/RegionOfInterest"]


def frames(n: int = 4) -> list[np.ndarray]:
    return [inspection_scene(48, 64, seed=i) for i in range(n)]


def header(i: int) -> object:
    return Header(stamp=Time(sec=100 + i, nanosec=250_000_000), frame_id="cam")


def image_msg(image: np.ndarray, i: int) -> object:
    return Image(
        header=header(i),
        height=image.shape[0],
        width=image.shape[1],
        encoding="mono8",
        is_bigendian=0,
        step=image.shape[1],
        data=image.ravel(),
    )


def compressed_msg(image: np.ndarray, i: int) -> object:
    ok, buf = cv2.imencode(".png", image)
    assert ok
    return Compressed(header=header(i), format="png", data=buf.ravel())


def info_msg() -> object:
    return CameraInfo(
        header=header(0),
        height=48,
        width=64,
        distortion_model="plumb_bob",
        d=np.array([0.1, 0.01, 0.0, 0.0, 0.0]),
        k=np.array([50.0, 0, 32, 0, 51.0, 24, 0, 0, 1]),
        r=np.eye(3).ravel(),
        p=np.zeros(12),
        binning_x=0,
        binning_y=0,
        roi=ROI(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
    )


def write(writer, images: list[np.ndarray], compressed: bool) -> None:
    kind = Compressed if compressed else Image
    topic = "/cam/image_raw" + ("/compressed" if compressed else "")
    conn = writer.add_connection(topic, kind.__msgtype__, typestore=STORE)
    info = writer.add_connection("/cam/camera_info", CameraInfo.__msgtype__, typestore=STORE)
    writer.write(
        info,
        1,
        STORE.serialize_ros1(info_msg(), CameraInfo.__msgtype__)
        if isinstance(writer, Writer1)
        else STORE.serialize_cdr(info_msg(), CameraInfo.__msgtype__),
    )
    for i, image in enumerate(images):
        msg = (compressed_msg if compressed else image_msg)(image, i)
        raw = (
            STORE.serialize_ros1(msg, kind.__msgtype__)
            if isinstance(writer, Writer1)
            else STORE.serialize_cdr(msg, kind.__msgtype__)
        )
        writer.write(conn, (100 + i) * 10**9, raw)


@pytest.mark.parametrize("compressed", [False, True])
@pytest.mark.parametrize("version", [1, 2])
def test_bag_round_trip(tmp_path: Path, version: int, compressed: bool) -> None:
    images = frames()
    path = tmp_path / ("run.bag" if version == 1 else "run2")
    with Writer1(path) if version == 1 else Writer2(path, version=9) as writer:
        write(writer, images, compressed)
    seq = open_dataset(path)
    assert seq.kind == "bag" and len(seq) == 4
    assert seq.timestamps.tolist() == [100.25, 101.25, 102.25, 103.25]
    assert seq.rig.left.fx == 50.0 and seq.rig.left.distortion[0] == 0.1
    for frame, image in zip(seq, images, strict=True):
        np.testing.assert_array_equal(frame.image, image)
    assert seq.info()["resolution"] == [64, 48]


def test_empty_bag_and_unknown_topic(tmp_path: Path) -> None:
    with Writer1(tmp_path / "empty.bag") as writer:
        writer.add_connection("/cam/image_raw", Image.__msgtype__, typestore=STORE)
    with pytest.raises(InputError, match="holds no messages"):
        open_dataset(tmp_path / "empty.bag")
    with Writer1(tmp_path / "one.bag") as writer:
        write(writer, frames(1), compressed=False)
    with pytest.raises(InputError, match=r"no image topic '/other'.*image_raw"):
        open_dataset(tmp_path / "one.bag", topic="/other")
    (tmp_path / "junk.bag").write_bytes(b"not a bag")
    with pytest.raises(InputError, match="not a readable ROS bag"):
        open_dataset(tmp_path / "junk.bag")
