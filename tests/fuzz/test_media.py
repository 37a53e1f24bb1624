"""Images, videos and bags, mutated, read in a separate process (OpenCV's and SQLite's
native decoders could crash the test run itself): each read gives frames or an
InputError / ConfigError naming the file — never another exception, never a crash.

The budget: mutations.py."""

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from aeroinspect.datasets.base import Frame
from aeroinspect.datasets.synthetic import inspection_scene

sys.path.insert(0, str(Path(__file__).parent))
from mutations import FUZZ, mutated

READER = r"""
import sys
from pathlib import Path

from aeroinspect.camera import CameraRig, PinholeCamera
from aeroinspect.datasets.media import iter_video, read_image
from aeroinspect.datasets.rosbag import BagSequence
from aeroinspect.errors import ConfigError, InputError


def bag(path):
    seq = BagSequence(path, rig=CameraRig(PinholeCamera(40.0, 40.0, 16.0, 12.0, (32, 24))))
    return [seq.frame(i) for i in range(len(seq))]


readers = {"image": read_image, "video": lambda p: list(iter_video(p)), "bag": bag}
for line in sys.stdin:
    kind, name, path = line.rstrip("\n").split(" ", 2)
    try:
        readers[kind](Path(path))
        print("ok", flush=True)
    except (InputError, ConfigError) as exc:
        print("named" if name in str(exc) else f"unnamed {exc}", flush=True)
    except Exception as exc:
        print(f"other {type(exc).__name__}: {' '.join(str(exc).split())[:200]}", flush=True)
"""


class Reader:
    """The reading process; restarted after a crash, which the read reports."""

    def __init__(self) -> None:
        self.process: subprocess.Popen | None = None

    def read(self, kind: str, name: str, path: Path) -> str:
        if self.process is None or self.process.poll() is not None:
            self.process = subprocess.Popen(
                [sys.executable, "-c", READER], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                text=True,
            )  # fmt: skip
        self.process.stdin.write(f"{kind} {name} {path}\n")
        self.process.stdin.flush()
        answer = self.process.stdout.readline().strip()
        if not answer:
            code = self.process.wait(timeout=10)
            self.process.stdin.close()
            self.process.stdout.close()
            return f"crashed (exit status {code})"
        return answer

    def close(self) -> None:
        if self.process is not None:
            self.process.stdin.close()
            self.process.wait(timeout=10)
            self.process.stdout.close()


@pytest.fixture(scope="module")
def reader() -> Iterator[Reader]:
    r = Reader()
    yield r
    r.close()


def encoded(suffix: str, image: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(suffix, image)
    assert ok
    return buf.tobytes()


SCENE = inspection_scene(24, 32, seed=3)
IMAGES = {
    "grey.png": encoded(".png", SCENE),
    "colour.png": encoded(".png", cv2.cvtColor(SCENE, cv2.COLOR_GRAY2BGR)),
    "deep.png": encoded(".png", SCENE.astype(np.uint16) * 256),  # refused: 16 bits
    "photo.jpg": encoded(".jpg", SCENE),
    "empty.png": b"",
}


def _video(folder: Path) -> bytes:
    path = folder / "v.avi"
    sink = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (32, 24))
    for i in range(3):
        sink.write(cv2.cvtColor(inspection_scene(24, 32, seed=i), cv2.COLOR_GRAY2BGR))
    sink.release()
    return path.read_bytes()


def _bag(folder: Path) -> Path:
    from aeroinspect.onboard.recorder import BagWriter

    writer = BagWriter(folder / "bag", stereo=False)
    for i in range(3):
        writer.add(Frame(i, 0.05 * i, inspection_scene(24, 32, seed=i)))
    writer.close()
    return folder / "bag"


def check(answer: str) -> None:
    assert answer in ("ok", "named"), answer


def test_the_unmutated_files_read_or_are_refused_by_name(reader: Reader, tmp_path: Path) -> None:
    for name, data in IMAGES.items():
        (tmp_path / name).write_bytes(data)
        answer = reader.read("image", name, tmp_path / name)
        assert answer == ("named" if name in ("deep.png", "empty.png") else "ok"), (name, answer)
    (tmp_path / "v.avi").write_bytes(_video(tmp_path / ".."))
    assert reader.read("video", "v.avi", tmp_path / "v.avi") == "ok"
    bag = _bag(tmp_path)
    assert reader.read("bag", "bag", bag) == "ok"


@FUZZ
@given(data=st.data())
def test_images(reader: Reader, tmp_path: Path, data) -> None:
    name = data.draw(st.sampled_from(sorted(IMAGES)))
    path = tmp_path / name
    path.write_bytes(data.draw(mutated(IMAGES[name])))
    check(reader.read("image", name, path))


@pytest.fixture(scope="module")
def video_bytes(tmp_path_factory: pytest.TempPathFactory) -> bytes:
    return _video(tmp_path_factory.mktemp("video"))


@FUZZ
@given(data=st.data())
def test_videos(reader: Reader, tmp_path: Path, video_bytes: bytes, data) -> None:
    path = tmp_path / "v.avi"
    path.write_bytes(data.draw(mutated(video_bytes)))
    check(reader.read("video", "v.avi", path))


@pytest.fixture(scope="module")
def bag_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    bag = _bag(tmp_path_factory.mktemp("bag"))
    return {p.name: p.read_bytes() for p in bag.iterdir()}


@FUZZ
@given(data=st.data())
def test_bags(reader: Reader, tmp_path: Path, bag_files: dict[str, bytes], data) -> None:
    """One of the bag's files (its metadata.yaml or its database) mutated."""
    bag = tmp_path / "bag"
    bag.mkdir(exist_ok=True)
    target = data.draw(st.sampled_from(sorted(bag_files)))
    for name, content in bag_files.items():
        (bag / name).write_bytes(data.draw(mutated(content)) if name == target else content)
    check(reader.read("bag", "bag", bag))
