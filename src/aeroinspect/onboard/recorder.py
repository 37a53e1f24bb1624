"""The flight recording: raw frames as an EuRoC dataset (and optionally a ROS 2 bag), the
odometry's poses, per-frame statistics, detections with their images, and a summary.

Everything is written under a hidden ``.NAME.partial-*`` folder beside the target and
moved into place by :meth:`Recorder.close`, so a recording that exists is complete; one
cut short by a hard kill stays hidden and partial.
"""

import csv
import json
import logging
import os
import shutil
import tempfile
import threading
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import yaml

from aeroinspect.camera import CameraRig, rig_to_mapping
from aeroinspect.datasets.base import Frame
from aeroinspect.datasets.euroc import EurocWriter
from aeroinspect.errors import InputError
from aeroinspect.onboard.queues import DropOldest
from aeroinspect.trajectory import Trajectory, write_tum

log = logging.getLogger(__name__)

SUMMARY = "onboard.json"


def event_counts(events: list[dict]) -> str:
    """``camera stalled ×2, corrupt frame ×1`` (in order of first occurrence), or none."""
    counts = Counter(e["kind"] for e in events)
    return ", ".join(f"{kind} ×{n}" for kind, n in counts.items()) or "none"


class BagWriter:
    """Raw frames as ``sensor_msgs/msg/Image`` (``/cam0/image_raw``, ``/cam1/image_raw``) in
    a ROS 2 bag, through rosbags (no ROS install needed)."""

    def __init__(self, path: Path, stereo: bool) -> None:
        from rosbags.rosbag2 import Writer
        from rosbags.typesys import Stores, get_typestore

        self.store = get_typestore(Stores.ROS2_HUMBLE)
        self.Image = self.store.types["sensor_msgs/msg/Image"]
        self.Header = self.store.types["std_msgs/msg/Header"]
        self.Time = self.store.types["builtin_interfaces/msg/Time"]
        self.writer = Writer(path, version=8)
        self.writer.open()
        topics = ["/cam0/image_raw", "/cam1/image_raw"][: 2 if stereo else 1]
        self.conns = [
            self.writer.add_connection(t, self.Image.__msgtype__, typestore=self.store)
            for t in topics
        ]

    def add(self, frame: Frame) -> None:
        ns = round(frame.timestamp * 1e9)
        stamp = self.Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)
        images = [frame.image, frame.right][: len(self.conns)]
        for conn, image, name in zip(self.conns, images, ("cam0", "cam1"), strict=False):
            colour = image.ndim == 3
            msg = self.Image(
                header=self.Header(stamp=stamp, frame_id=name),
                height=image.shape[0],
                width=image.shape[1],
                encoding="bgr8" if colour else "mono8",
                is_bigendian=0,
                step=image.shape[1] * (3 if colour else 1),
                data=np.ascontiguousarray(image).reshape(-1),
            )
            self.writer.write(conn, ns, self.store.serialize_cdr(msg, self.Image.__msgtype__))

    def close(self) -> None:
        self.writer.close()


class Recorder:
    """Writes a recording into ``root`` (which must not exist yet). Frames go through a
    bounded queue to a writer thread; if the disk cannot keep up the oldest queued frames
    are dropped from the recording and counted (``frames_dropped``)."""

    def __init__(self, root: Path, rig: CameraRig, bag: bool = False, backlog: int = 200) -> None:
        if root.exists() and any(root.iterdir()):
            raise InputError(f"{root}: already exists and is not empty; choose a new folder")
        root.parent.mkdir(parents=True, exist_ok=True)
        self.root = root
        self.staging = Path(tempfile.mkdtemp(prefix=f".{root.name}.partial-", dir=root.parent))
        self.rig = rig
        self.euroc = EurocWriter(self.staging, rig, png_compression=1)
        self.bag_wanted = bag
        (self.staging / "CAM.yaml").write_text(yaml.safe_dump(rig_to_mapping(rig)))
        (self.staging / "detections").mkdir()
        self._detections = (self.staging / "detections.jsonl").open("w")
        self._lock = threading.Lock()
        self._queue: DropOldest[Frame] = DropOldest(backlog)
        self._thread = threading.Thread(target=self._write_frames, name="recorder", daemon=True)
        self._thread.start()
        self.frames_written = 0
        self.detections_written = 0
        self.error: str | None = None

    @property
    def frames_dropped(self) -> int:
        return self._queue.dropped

    def add_frame(self, frame: Frame) -> None:
        self._queue.put(frame)

    def _write_frames(self) -> None:
        """The writer thread (the bag's SQLite handle must live in the thread using it)."""
        bag = BagWriter(self.staging / "bag", self.rig.stereo) if self.bag_wanted else None
        try:
            while (frame := self._queue.get()) is not None:
                self.euroc.add(frame)
                if bag is not None:
                    bag.add(frame)
                self.frames_written += 1
        except (OSError, InputError) as exc:  # the run goes on; close() reports it
            why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            self.error = f"recording {self.root}: frame writing stopped ({why})"
            log.error(self.error)
            self._queue.close(drain=False)
        finally:
            if bag is not None:
                bag.close()

    def add_detections(self, frame: int, image: np.ndarray, records: list[dict]) -> None:
        """One detector run: its image (JPEG, as the detector saw it) and one JSON line
        per detection (the records gain the image's name)."""
        name = f"detections/{frame:06d}.jpg"
        cv2.imwrite(str(self.staging / name), image, [cv2.IMWRITE_JPEG_QUALITY, 92])
        with self._lock:
            for record in records:
                self._detections.write(json.dumps({**record, "image": name}) + "\n")
                self.detections_written += 1
            self._detections.flush()

    def close(self, poses: Trajectory, stats: list[dict], summary: dict[str, object]) -> Path:
        """Finish the frames, write poses (TUM), ``stats.csv`` and the summary, and move
        the recording into place. If writing frames failed during the run (a full disk),
        the recording still closes, with the frames written before the failure, and its
        summary says it is incomplete and why; an :class:`InputError` then says so too.
        If even that cannot be written, the error names the folder that holds what was."""
        self._queue.close(drain=True)
        self._thread.join()
        try:
            self._detections.close()
            self.euroc.finish()
            write_tum(self.staging / "poses.txt", poses)
            if stats:
                with (self.staging / "stats.csv").open("w", newline="") as handle:
                    keys = list(dict.fromkeys(k for row in stats for k in row))
                    writer = csv.DictWriter(handle, fieldnames=keys)
                    writer.writeheader()
                    writer.writerows(stats)
            summary = {
                **summary,
                "recording": {
                    "frames": self.frames_written,
                    "frames_dropped": self.frames_dropped,
                    "detections": self.detections_written,
                    "bag": self.bag_wanted,
                    "complete": self.error is None,
                    "error": self.error,
                },
            }
            (self.staging / SUMMARY).write_text(json.dumps(summary, indent=2) + "\n")
        except OSError as exc:
            raise InputError(
                f"recording {self.root}: {exc.strerror or exc}; what was written is in "
                f"{self.staging}"
            ) from None
        if self.root.exists():
            self.root.rmdir()  # empty (checked at the start)
        os.replace(self.staging, self.root)
        if self.error is not None:
            raise InputError(
                f"{self.error}; the recording in {self.root} is incomplete: the "
                f"{self.frames_written} frames before it"
            )
        return self.root

    def abort(self) -> None:
        """Drop everything (an error before the run started)."""
        self._queue.close(drain=False)
        self._thread.join()
        self._detections.close()
        shutil.rmtree(self.staging, ignore_errors=True)
