"""ROS 1 (``.bag``) and ROS 2 (folder with ``metadata.yaml``) bags, through rosbags.

Frames come from one ``sensor_msgs/Image`` (mono8, bgr8, rgb8) or
``sensor_msgs/CompressedImage`` topic, stamped by their headers. The camera comes from a
camera file or, failing that, from a ``sensor_msgs/CameraInfo`` topic in the bag.
"""

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import cv2
import numpy as np
from rosbags.highlevel import AnyReader

from aeroinspect.camera import CameraRig, PinholeCamera
from aeroinspect.datasets.base import Frame, Sequence
from aeroinspect.errors import AeroinspectError, InputError

IMAGE_TYPES = ("sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage")
INFO_TYPE = "sensor_msgs/msg/CameraInfo"


def is_bag(path: Path) -> bool:
    return (path.is_file() and path.suffix == ".bag") or (path / "metadata.yaml").is_file()


@contextmanager
def _open(path: Path) -> Iterator[AnyReader]:
    reader = AnyReader([path])
    try:
        reader.open()
    except Exception as exc:  # rosbags raises its own, varied errors for unreadable bags
        raise InputError(f"{path}: not a readable ROS bag ({exc})") from None
    try:
        yield reader
    except AeroinspectError:
        raise
    except Exception as exc:  # rosbags, SQLite and the message decoder on a damaged bag
        raise InputError(f"{path}: a damaged ROS bag ({type(exc).__name__}: {exc})") from None
    finally:
        reader.close()


def decode(msg: object, msgtype: str, where: str) -> np.ndarray:
    """An 8-bit grey or BGR image from an Image or CompressedImage message."""
    if msgtype.endswith("CompressedImage"):
        image = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_UNCHANGED)
        if image is None:
            raise InputError(f"{where}: compressed image ({msg.format}) cannot be decoded")
        return image
    h, w, enc = int(msg.height), int(msg.width), str(msg.encoding)
    data = np.frombuffer(bytes(msg.data), np.uint8)
    channels = {"mono8": 1, "8UC1": 1, "bgr8": 3, "rgb8": 3, "8UC3": 3}
    if enc not in channels:
        raise InputError(f"{where}: image encoding {enc!r} is not supported (mono8, bgr8, rgb8)")
    c = channels[enc]
    rows = data.reshape(h, int(msg.step))[:, : w * c]
    image = rows.reshape(h, w, c) if c == 3 else rows.reshape(h, w)
    return cv2.cvtColor(image, cv2.COLOR_RGB2BGR) if enc == "rgb8" else image.copy()


def _stamp(msg: object, fallback_ns: int) -> float:
    header = getattr(msg, "header", None)
    if header is not None and (header.stamp.sec or header.stamp.nanosec):
        return header.stamp.sec + header.stamp.nanosec * 1e-9
    return fallback_ns * 1e-9


class BagSequence(Sequence):
    kind = "bag"

    def __init__(self, path: Path, topic: str | None = None, rig: CameraRig | None = None) -> None:
        with _open(path) as reader:
            images = {c.topic: c.msgtype for c in reader.connections if c.msgtype in IMAGE_TYPES}
            if not images:
                raise InputError(f"{path}: no sensor_msgs/Image or CompressedImage topic")
            if topic is None:
                if len(images) > 1:
                    raise InputError(
                        f"{path}: several image topics ({', '.join(sorted(images))});"
                        " choose one with --topic"
                    )
                topic = next(iter(images))
            if topic not in images:
                raise InputError(
                    f"{path}: no image topic {topic!r}; image topics: {', '.join(sorted(images))}"
                )
            self.topic, self.msgtype = topic, images[topic]
            connections = [c for c in reader.connections if c.topic == topic]
            stamps, first = [], None
            for connection, ns, raw in reader.messages(connections=connections):
                msg = reader.deserialize(raw, connection.msgtype)
                stamps.append(_stamp(msg, ns))
                if first is None:
                    first = decode(msg, connection.msgtype, f"{path}:{topic}")
            if first is None:
                raise InputError(f"{path}: topic {topic} holds no messages")
            notes: tuple[str, ...] = (f"topic {topic} ({self.msgtype})",)
            if rig is None:
                rig = self._camera_info(reader, path, first.shape[1::-1])
                notes = (*notes, "camera from the bag's CameraInfo")
        order = np.argsort(stamps, kind="stable")
        if not np.array_equal(order, np.arange(len(stamps))):
            raise InputError(f"{path}: {topic} messages are not in header-stamp order")
        super().__init__(path, rig, np.array(stamps), None, None, notes)

    @staticmethod
    def _camera_info(reader: AnyReader, path: Path, size: tuple[int, int]) -> CameraRig:
        infos = [c for c in reader.connections if c.msgtype == INFO_TYPE]
        if not infos:
            raise InputError(f"{path}: no CameraInfo topic; give --camera CAM.yaml")
        for connection, _, raw in reader.messages(connections=infos[:1]):
            msg = reader.deserialize(raw, connection.msgtype)
            k = np.asarray(msg.k, np.float64)
            dist = tuple(float(v) for v in msg.d)[:5] or (0.0, 0.0, 0.0, 0.0)
            cam = PinholeCamera(
                k[0],
                k[4],
                k[2],
                k[5],
                (int(size[0]), int(size[1])),
                dist if len(dist) >= 4 else (0.0, 0.0, 0.0, 0.0),
            )
            return CameraRig(cam)
        raise InputError(f"{path}: the CameraInfo topic holds no messages")

    def __iter__(self) -> Iterator[Frame]:
        with _open(self.path) as reader:
            connections = [c for c in reader.connections if c.topic == self.topic]
            for i, (connection, _, raw) in enumerate(reader.messages(connections=connections)):
                msg = reader.deserialize(raw, connection.msgtype)
                image = decode(msg, connection.msgtype, f"{self.path}:{self.topic}")
                yield Frame(i, float(self.timestamps[i]), image)

    def _load(self, index: int) -> Frame:
        for frame in self:
            if frame.index == index:
                return frame
        raise IndexError(index)
