"""An image folder or a video file, with a camera file (CAM.yaml, ORB-SLAM or EuRoC YAML).

Timestamps: an image named by a number (``1403715273262142976.png``, ``0.05.png``) carries
it (ns when it has 16 or more digits, else seconds); otherwise frames are spaced at
``fps`` and the dataset says the timestamps are assumed. A video uses its own frame rate.
"""

from pathlib import Path

import cv2
import numpy as np

from aeroinspect.camera import CameraRig
from aeroinspect.datasets.base import Frame, Sequence
from aeroinspect.datasets.media import folder_images, iter_video, open_video, read_image
from aeroinspect.errors import InputError


def _stamps_from_names(files: tuple[Path, ...]) -> np.ndarray | None:
    try:
        values = [float(p.stem) for p in files]
    except ValueError:
        return None
    return np.array(
        [
            v / 1e9 if len(p.stem.split(".")[0]) >= 16 else v
            for v, p in zip(values, files, strict=True)
        ]
    )


class FolderSequence(Sequence):
    kind = "folder"

    def __init__(self, path: Path, rig: CameraRig, fps: float = 20.0) -> None:
        self.files = folder_images(path)
        stamps = _stamps_from_names(self.files)
        assumed = None
        if stamps is None:
            stamps, assumed = np.arange(len(self.files)) / fps, fps
        super().__init__(path, rig, stamps, None, assumed)

    def _load(self, index: int) -> Frame:
        return Frame(index, float(self.timestamps[index]), read_image(self.files[index]))


class VideoSequence(Sequence):
    """A video file; frames are decoded in order (random access re-reads from the start)."""

    kind = "video"

    def __init__(self, path: Path, rig: CameraRig) -> None:
        capture, info = open_video(path)
        reported = int(capture.get(cv2.CAP_PROP_FRAME_COUNT))
        count = reported if reported > 0 else sum(1 for _ in iter_video(path))
        capture.release()
        if count <= 0:
            raise InputError(f"{path}: no frames")
        super().__init__(path, rig, np.arange(count) / info.fps, None, info.fps)

    def _load(self, index: int) -> Frame:
        for i, image in enumerate(iter_video(self.path)):
            if i == index:
                return Frame(index, float(self.timestamps[index]), image)
        raise InputError(f"{self.path}: frame {index} could not be decoded")

    def __iter__(self):
        for i, image in enumerate(iter_video(self.path)):
            if i >= len(self):
                return
            yield Frame(i, float(self.timestamps[i]), image)
