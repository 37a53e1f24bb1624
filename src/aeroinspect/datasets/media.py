"""Reading and writing images, image folders and videos, with one-line errors for bad input."""

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from aeroinspect.errors import InputError

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".pgm", ".ppm", ".webp")
VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".m4v")
_FOURCC = {".avi": "MJPG"}


def is_image_path(path: Path) -> bool:
    return path.suffix.lower() in IMAGE_SUFFIXES


def is_video_path(path: Path) -> bool:
    return path.suffix.lower() in VIDEO_SUFFIXES


def read_image(path: Path) -> np.ndarray:
    """An 8-bit image as stored: ``(H, W)`` grey, ``(H, W, 3)`` BGR or ``(H, W, 4)`` BGRA."""
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None or image.size == 0:
        raise InputError(f"{path}: not a readable image (corrupt or unsupported format)")
    if image.dtype != np.uint8:
        raise InputError(f"{path}: {image.dtype} pixels; only 8-bit images are supported")
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim == 3 and image.shape[2] not in (3, 4):
        raise InputError(f"{path}: {image.shape[2]} channels; expected 1, 3 or 4")
    return image


def write_image(path: Path, image: np.ndarray, params: Sequence[int] = ()) -> None:
    """Write ``image`` (``params``: OpenCV's ``IMWRITE_*`` pairs); :class:`InputError` if
    OpenCV cannot encode it to ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path), image, list(params)):
        raise InputError(f"{path}: could not write the image (check the extension)")


@dataclass(frozen=True)
class VideoInfo:
    fps: float
    width: int
    height: int


def open_video(path: Path) -> tuple[cv2.VideoCapture, VideoInfo]:
    """Open a video for reading; :class:`InputError` if it is missing or unreadable."""
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    capture = cv2.VideoCapture(str(path))
    ok, first = capture.read() if capture.isOpened() else (False, None)
    if not ok:
        capture.release()
        raise InputError(f"{path}: not a readable video, or it has no frames")
    capture.set(cv2.CAP_PROP_POS_FRAMES, 0)
    fps = capture.get(cv2.CAP_PROP_FPS)
    info = VideoInfo(fps=fps if fps > 0 else 20.0, width=first.shape[1], height=first.shape[0])
    return capture, info


def iter_video(path: Path) -> Iterator[np.ndarray]:
    """Yield the ``(H, W, 3)`` BGR frames of a video in order."""
    capture, _ = open_video(path)
    try:
        while True:
            ok, frame = capture.read()
            if not ok:
                return
            yield frame
    finally:
        capture.release()


def count_frames(path: Path) -> int:
    """Number of frames a video decodes to (decodes it: the container's count can lie)."""
    return sum(1 for _ in iter_video(path))


class VideoSink:
    """Write BGR frames to a video file at ``fps``; the codec follows the extension."""

    def __init__(self, path: Path, fps: float, width: int, height: int) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        fourcc = cv2.VideoWriter_fourcc(*_FOURCC.get(path.suffix.lower(), "mp4v"))
        self._writer = cv2.VideoWriter(str(path), fourcc, fps, (width, height), True)
        if not self._writer.isOpened():
            raise InputError(f"{path}: cannot write a video with this extension")
        self.path = path

    def write(self, frame: np.ndarray) -> None:
        if frame.ndim == 2:
            frame = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
        self._writer.write(frame)

    def close(self) -> None:
        self._writer.release()

    def __enter__(self) -> "VideoSink":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class Source:
    """One input: an image file, a video file, or a folder of image files."""

    kind: str
    path: Path
    images: tuple[Path, ...] = field(default=())


def folder_images(folder: Path) -> tuple[Path, ...]:
    """The image files of ``folder``, sorted; hidden entries (``.name``) are skipped.

    Raises:
        InputError: if the folder is empty, or holds anything but image files.
    """
    entries = sorted(p for p in folder.iterdir() if not p.name.startswith("."))
    if not entries:
        raise InputError(f"{folder}: folder is empty")
    for entry in entries:
        if entry.is_dir():
            raise InputError(
                f"{folder}: contains the sub-folder {entry.name!r}; pass it separately"
            )
        if not is_image_path(entry):
            raise InputError(
                f"{folder}: contains {entry.name!r}, which is not an image "
                f"({', '.join(IMAGE_SUFFIXES)}); move it out or pass the images one by one"
            )
    return tuple(entries)


def resolve_inputs(paths: Sequence[Path]) -> list[Source]:
    """Classify and check every input before any work starts."""
    if not paths:
        raise InputError("no input given")
    sources = []
    for path in paths:
        if path.is_dir():
            sources.append(Source("folder", path, folder_images(path)))
        elif not path.exists():
            raise InputError(f"{path}: no such file or folder")
        elif is_image_path(path):
            sources.append(Source("image", path))
        elif is_video_path(path):
            sources.append(Source("video", path))
        else:
            raise InputError(
                f"{path}: unknown kind of file; expected an image ({', '.join(IMAGE_SUFFIXES)}), "
                f"a video ({', '.join(VIDEO_SUFFIXES)}) or a folder"
            )
    return sources
