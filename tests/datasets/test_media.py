"""Image, folder and video I/O with one-line errors."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from aeroinspect.datasets.media import (
    VideoSink,
    count_frames,
    folder_images,
    iter_video,
    read_image,
    resolve_inputs,
    write_image,
)
from aeroinspect.errors import InputError


def test_image_round_trip_keeps_grey_and_colour(tmp_path: Path, textured: np.ndarray) -> None:
    write_image(tmp_path / "g.png", textured)
    colour = np.dstack([textured, textured // 2, 255 - textured])
    write_image(tmp_path / "sub" / "c.png", colour)
    np.testing.assert_array_equal(read_image(tmp_path / "g.png"), textured)
    np.testing.assert_array_equal(read_image(tmp_path / "sub" / "c.png"), colour)


def test_read_image_errors(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file"):
        read_image(tmp_path / "missing.png")
    (tmp_path / "bad.png").write_bytes(b"definitely not a png")
    with pytest.raises(InputError, match="not a readable image"):
        read_image(tmp_path / "bad.png")
    cv2.imwrite(str(tmp_path / "deep.png"), np.zeros((4, 4), np.uint16))
    with pytest.raises(InputError, match="8-bit"):
        read_image(tmp_path / "deep.png")


def test_folder_rules(tmp_path: Path, textured: np.ndarray) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(InputError, match="empty"):
        folder_images(empty)
    mixed = tmp_path / "mixed"
    write_image(mixed / "b.png", textured)
    write_image(mixed / "a.jpg", textured)
    (mixed / ".hidden").write_text("ignored")
    assert [p.name for p in folder_images(mixed)] == ["a.jpg", "b.png"]
    (mixed / "notes.txt").write_text("junk")
    with pytest.raises(InputError, match=r"notes\.txt"):
        folder_images(mixed)
    (mixed / "notes.txt").unlink()
    (mixed / "nested").mkdir()
    with pytest.raises(InputError, match="sub-folder 'nested'"):
        folder_images(mixed)


def test_resolve_inputs_classifies(tmp_path: Path, textured: np.ndarray) -> None:
    write_image(tmp_path / "x.png", textured)
    (tmp_path / "clip.mp4").write_bytes(b"")
    (tmp_path / "data.csv").write_text("1,2")
    kinds = [s.kind for s in resolve_inputs([tmp_path / "x.png", tmp_path / "clip.mp4"])]
    assert kinds == ["image", "video"]
    with pytest.raises(InputError, match="unknown kind"):
        resolve_inputs([tmp_path / "data.csv"])
    with pytest.raises(InputError, match="no such file or folder"):
        resolve_inputs([tmp_path / "nope.png"])
    with pytest.raises(InputError, match="no input"):
        resolve_inputs([])


def test_video_round_trip(tmp_path: Path, textured: np.ndarray) -> None:
    path = tmp_path / "v.avi"
    with VideoSink(path, 10.0, textured.shape[1], textured.shape[0]) as sink:
        for i in range(7):
            sink.write(np.clip(textured.astype(int) + 10 * i, 0, 255).astype(np.uint8))
    frames = list(iter_video(path))
    assert len(frames) == 7 == count_frames(path)
    assert frames[0].shape == (*textured.shape, 3)
    assert frames[6].mean() > frames[0].mean() + 40


def test_unreadable_video(tmp_path: Path) -> None:
    (tmp_path / "v.mp4").write_bytes(b"\x00" * 100)
    with pytest.raises(InputError, match="not a readable video"):
        list(iter_video(tmp_path / "v.mp4"))
